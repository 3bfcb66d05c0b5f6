"""Rerun recordings of a run: every recorded port an entity, sent as columns, laid out, self-describing.

The engine hands the recorder the preallocated result arrays and tells it which rows are final;
the recorder sends those rows as columns (``send_columns``, never one call per sample), in chunks
while a long run goes on, to a ``.rrd`` file and, with ``--spawn`` / ``--serve``, to a viewer.

Layout of a recording
---------------------
* ``/<block path>/<port>``: one entity per recorded signal under its public name (subsystems
  nested: ``ctrl.eso.z3`` is ``/ctrl/eso/z3``, the subsystem output ``ctrl.alpha`` is ``/ctrl/alpha``), a scalar series (a width-N port: N series), on the
  timelines ``step`` (sequence: the runner step) and ``sim_time`` (duration).
* Batches: variant ``i`` under its own subtree, ``/v03/car/zs``; only a selection of the
  variants is recorded by default (``recording.max_variants``).
* ``/blockrun/diagram``: the diagram's YAML; ``/blockrun/meta``: a JSON document with the
  resolved parameters of every block and variant, the seeds, the sweep, the YAML of every
  subsystem file and the blockrun version; ``/blockrun/run``: status and wall time of the run.
  :func:`load_recorded` rebuilds the diagram from these alone.
* The blueprint (layout) travels inside the file: the diagram's ``views:`` as stacked
  time-series panels, or by default one panel per block.

Modules: :mod:`.config` (the ``recording:`` section, checked at load), :mod:`.writer` (the
recorder the engine feeds), :mod:`.viewer` (the viewer process), :mod:`.reader` (reading back).

Rerun itself is imported only when a recording is made: ``--no-rerun`` costs nothing.
"""

from .config import AUTO_RATE_HZ, RecordingConfig, pick_variants, recording_config, row_stride
from .reader import Recording, load_recorded, read_recording
from .viewer import rerun_binary, start_viewer
from .writer import META_ROOT, PALETTE, NullRecorder, RerunRecorder, entity_path, make_recorder

__all__ = [
    "RecordingConfig",
    "make_recorder",
    "NullRecorder",
    "RerunRecorder",
    "entity_path",
    "recording_config",
    "read_recording",
    "load_recorded",
    "rerun_binary",
    "start_viewer",
    "pick_variants",
    "row_stride",
    "Recording",
    "AUTO_RATE_HZ",
    "PALETTE",
    "META_ROOT",
]
