"""User block types: from a module named on the command line, or from an installed entry point.
A diagram file alone never imports code."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from runner.api import simulate
from runner.block import load_plugins, registry
from runner.errors import DiagramError

BLOCK_SRC = textwrap.dedent('''
    from runner.block import Block, BlockParams, Port, param, register

    @register("{name}")
    class Cube(Block):
        """y = c u^3."""

        class Params(BlockParams):
            c: float = param(1.0, "-", "coefficient")

        inputs = (Port("u"),)
        outputs = (Port("y"),)

        def output(self, t, x, u, p):
            return (p.c * u[0] ** 3,)
''')


def diagram(type_name):
    return {
        "name": "plug",
        "sim": {"t_end": 0.1, "dt": 0.01},
        "blocks": {
            "s": {"type": "constant", "params": {"value": 2.0}},
            "c": {"type": type_name, "params": {"c": 0.5}},
        },
        "connections": [{"from": "s.y", "to": "c.u"}],
    }


def test_entry_point_plugin(tmp_path, monkeypatch):
    """An installed package's `blockrun.blocks` entry point registers its types."""
    pkg = tmp_path / "mycubes"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(BLOCK_SRC.format(name="ep_cube"))
    dist = tmp_path / "mycubes-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mycubes\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[blockrun.blocks]\ncubes = mycubes\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(DiagramError, match="unknown block type 'ep_cube'"):
        simulate(diagram("ep_cube"))  # the diagram alone does not import anything
    load_plugins()
    assert "ep_cube" in registry()
    res = simulate(diagram("ep_cube"))
    np.testing.assert_allclose(res["c.y"][:, 0], 0.5 * 8.0)


def test_module_plugin(tmp_path, monkeypatch):
    (tmp_path / "my_blocks_mod.py").write_text(BLOCK_SRC.format(name="mod_cube"))
    monkeypatch.syspath_prepend(str(tmp_path))
    load_plugins(["my_blocks_mod"])
    res = simulate(diagram("mod_cube"))
    np.testing.assert_allclose(res["c.y"][:, 0], 4.0)
    sys.modules.pop("my_blocks_mod", None)


def test_yaml_python_tags_are_rejected(tmp_path):
    marker = tmp_path / "pwned"
    text = textwrap.dedent(f"""
        name: evil
        blocks:
          a: !!python/object/apply:os.system ["touch {marker}"]
    """)
    with pytest.raises(DiagramError, match="invalid YAML"):
        simulate(text)
    assert not marker.exists()
