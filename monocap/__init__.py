"""monocap: an ordinary video from one camera to a BVH motion-capture file, on your own skeleton.

The app package: command line, pipelines chaining `capture`, `solver`, `synthetic` and `bvh`, progress reporting
and the mapping of every package's errors to one-line messages and exit codes.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("monocap")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"
