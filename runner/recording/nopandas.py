"""Let pyarrow settle that pandas is not there, so that a recording does not import pandas (a run cost).

pyarrow imports pandas the first time it converts anything that is not a numpy array
(``pa.array`` of a Python list asks its pandas shim whether the list might be a pandas object,
and the shim's first question imports pandas: 0.25-0.45 s of CPU on this project's machine,
with pyarrow's pandas glue). rerun converts lists with ``pa.array`` as it builds the
blueprint and the names of the series, so a recording paid for pandas, which neither rerun's
file writing nor blockrun uses.

:func:`settle_without_pandas` asks the shim that first question once while ``import pandas``
fails in this thread (a finder on ``sys.meta_path`` raises ImportError for it during one
``pa.array([])``, and is removed at once), so the shim records "no pandas" and converts lists
as the plain sequences they are. The arrays pyarrow makes are the same: its pandas check only recognises pandas
objects, which a recording does not hold. Anything that asks pyarrow for pandas explicitly
(``Table.to_pandas``, ``pa.Table.from_pandas``) still gets it: the shim imports pandas then,
as it does whenever it was told "no pandas" before. What changes in the process is only that
a pandas ``Series`` handed to ``pa.array`` later is read as a sequence of its values.

It does nothing when pandas is imported already (nothing to save), when pyarrow's shim has
asked before, or when anything is not as expected (another pyarrow): pyarrow then behaves as
it always did.
"""

from __future__ import annotations

import sys
import threading

__all__ = ["settle_without_pandas"]


class _NoPandas:
    """A finder that refuses ``pandas`` (and its submodules) to one thread."""

    def __init__(self):
        self.thread = threading.get_ident()

    def find_spec(self, name, path=None, target=None):
        if (name == "pandas" or name.startswith("pandas.")) and threading.get_ident() == self.thread:
            raise ImportError(f"{name} is not imported for a recording (runner.recording.nopandas)")
        return None


def settle_without_pandas() -> bool:
    """Have pyarrow's pandas shim settle on "no pandas" without importing pandas.

    Returns True when it did; False when it left everything as it was (pandas imported already,
    or an unexpected pyarrow). Never raises.
    """
    if "pandas" in sys.modules:
        return False
    try:
        import pyarrow as pa  # noqa: PLC0415 - rerun imports it anyway

        if getattr(pa.lib, "_pandas_api", None) is None:
            return False
        finder = _NoPandas()
        sys.meta_path.insert(0, finder)
        try:
            pa.array([])  # the shim's first question: "is this list a pandas object?"
        finally:
            sys.meta_path.remove(finder)
    except Exception:  # noqa: BLE001 - pyarrow as it is: it imports pandas when it first needs to
        return False
    return "pandas" not in sys.modules
