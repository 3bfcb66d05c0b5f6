"""Built-in block types: the library blockrun installs under the ``blockrun.blocks`` entry point.

Importing this package imports every module in it: the block types register by name, and
``quarter_car_report`` registers the paper's post-run report and the ``metrics:`` section.
"""

import importlib
import pkgutil

for _m in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    if not _m.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_m.name}")
