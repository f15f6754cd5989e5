"""A non-editable ``pip install .`` must ship the bundled scenarios and models."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_non_editable_install(tmp_path):
    build = tmp_path / "build"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            str(ROOT),
            "--target",
            str(build),
        ],
        check=True,
        cwd=tmp_path,
    )
    assert (build / "mrpp_mj" / "scenarios" / "paper_s1.yaml").is_file()
    for model in ("holonomic", "diff_drive"):
        assert (build / "mrpp_mj" / "models" / f"{model}.xml").is_file()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(build)
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import mrpp_mj, sys; from mrpp_mj.cli import main; print(mrpp_mj.__file__);"
            "sys.exit(main(['plan', 'paper-s1', '--json']))",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert str(build) in r.stdout
    # the installed copy finds its models and runs a mission headless
    out = tmp_path / "run"
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from mrpp_mj.cli import main;"
            f"sys.exit(main(['run', 'paper-s1', '--model', 'diff_drive', '--out', {str(out)!r}]))",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "SUCCESS" in r.stdout and (out / "summary.json").is_file()
