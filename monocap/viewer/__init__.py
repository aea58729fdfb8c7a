"""The browser viewer of `monocap view`: BVH files packed as float32 blobs, a loopback web server, a three.js page.

`pack_motion` turns a `bvh.Motion` into a header and binary blobs (metres, Y up); `serve_in_background` serves them
and returns ``(url, stop)``; the page (``static/index.html``, ``static/viewer.js``) draws with three.js, shipped in
``static/three/`` so the viewer works offline.
"""

from .data import PackedMotion as PackedMotion
from .data import pack_motion as pack_motion
from .data import scene_positions as scene_positions
from .data import unpack_positions as unpack_positions
from .data import unpack_values as unpack_values
from .server import DEFAULT_PORT as DEFAULT_PORT
from .server import free_port as free_port
from .server import make_server as make_server
from .server import serve_in_background as serve_in_background
from .server import url_of as url_of
