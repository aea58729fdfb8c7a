"""`monocap batch`: many clips at once on Ray, from a laptop to a cluster.

- `inputs`: files, folders, globs and manifests -> one `Source` per clip, videos and keypoint files told apart by
  content;
- `plan`: each clip's job and outputs (mirrored under the output folder), checked before any work; ``--resume``;
- `worker`: the Ray actor that converts one clip at a time (the model and the compiled solver loaded once);
- `engine`: Ray started locally (loopback only) or joined, the workers, scheduling with `ray.wait`, a retry when a
  worker dies, Ctrl-C;
- `summary`: ``summary.csv`` and ``summary.json``;
- `driver`: all of it together, with the progress bar.

Ray (``pip install 'monocap[cluster]'``) is imported only when a batch runs.
"""

from .driver import BatchOutcome as BatchOutcome
from .driver import run_batch as run_batch
from .engine import EngineSettings as EngineSettings
from .inputs import Source as Source
from .inputs import find_sources as find_sources
from .plan import Clip as Clip
from .plan import Plan as Plan
from .plan import plan_batch as plan_batch
from .worker import BatchWorker as BatchWorker
from .worker import ClipResult as ClipResult
