"""package:// meshes of a URDF given by path: Pinocchio's package_dirs search and --package-dir."""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import example_robot_data as erd

from nf_pin.arm import Arm
from nf_pin.arm.urdf import PACKAGE_DIRS_ENV, package_search_dirs
from nf_pin.cli.main import main

UR5 = Path(erd.getModelPath("ur_description/urdf/ur5_robot.urdf")) / "ur_description/urdf/ur5_robot.urdf"


def test_example_robot_data_ur5_by_path_loads_its_meshes():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "mesh file(s) not found" would raise
        arm = Arm.load(str(UR5))
    meshes = [g.meshPath for g in arm.visual_model.geometryObjects]
    assert len(meshes) == 7 and all(Path(m).is_file() and m.endswith(".dae") for m in meshes)


def test_package_dir_option_on_a_urdf_outside_its_package(tmp_path, capsys, monkeypatch):
    """A URDF copied away from its package: its meshes are missing, until --package-dir names the package's parent."""
    monkeypatch.setenv(PACKAGE_DIRS_ENV, "")
    mesh = UR5.parents[1] / "meshes" / "ur5" / "visual" / "base.dae"
    pkg = tmp_path / "pkgs" / "my_robot" / "meshes"
    pkg.mkdir(parents=True)
    shutil.copy(mesh, pkg / "base.dae")
    text = UR5.read_text()
    text = re.sub(r'filename="package://[^"]*/visual/base\.dae"', 'filename="package://my_robot/meshes/base.dae"', text)
    text = re.sub(r'<mesh filename="package://example-robot-data[^"]*"\s*/>', '<box size="0.1 0.1 0.1"/>', text)
    urdf = tmp_path / "elsewhere" / "ur5.urdf"
    urdf.parent.mkdir()
    urdf.write_text(text)
    assert tmp_path / "pkgs" not in package_search_dirs(urdf)
    argv = ["verify", str(urdf), "--samples", "3"]

    def mesh_warnings(args) -> list[str]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(args) == 0
        return [str(w.message) for w in caught if "mesh file" in str(w.message)]

    [missing] = mesh_warnings(argv)
    assert "1 mesh file(s) not found (package://my_robot/meshes/base.dae)" in missing
    assert mesh_warnings([*argv, "--package-dir", str(tmp_path / "pkgs")]) == []
    assert main([*argv, "--package-dir", str(tmp_path / "nowhere")]) == 2
    assert "--package-dir" in capsys.readouterr().err
