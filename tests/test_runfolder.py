"""Run folders are written atomically, refused when incomplete, damaged or mixed, and
their JSON is strict."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flatfloor.cli import main
from flatfloor.io.runfolder import (
    MANIFEST,
    RunFolderError,
    check_out_path,
    dumps_json,
    read_run,
    record_outputs,
    staged_run,
    write_metrics,
    write_run,
)
from flatfloor.model.platform import Platform


def _series(n: int = 50) -> dict:
    t = np.linspace(0.0, 1.0, n)
    x = np.zeros((n, 7))
    x[:, 0] = 0.1 * t
    return {"t": t, "x_true": x, "y_meas": x.copy(), "x_ref": x.copy(), "valves": np.zeros((n, 8), bool),
            "tau": np.zeros(n), "floor_wrench": np.zeros((n, 3))}


CONFIG = {"platform": Platform.default().to_dict(), "floor": "flat"}


def _strict_load(path):
    def refuse(token):
        raise AssertionError(f"{path}: non-standard JSON token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_a_written_folder_has_a_manifest_of_every_file(tmp_path):
    out = write_run(tmp_path / "run", CONFIG, _series(), {"e_x": 0.1})
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["state"] == "complete"
    files = {p.relative_to(out).as_posix(): p.stat().st_size for p in out.rglob("*") if p.is_file()}
    files.pop(MANIFEST)
    assert manifest["files"] == files
    assert read_run(out).metrics == {"e_x": 0.1}
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging folder left beside it


def test_a_run_folder_has_the_permissions_of_any_folder_the_user_makes(tmp_path):
    """Staged in a folder of its own, it is not left private (tempfile.mkdtemp's 0o700):
    the lab's other users read it as they read the user's other folders."""
    import os
    import stat

    umask = os.umask(0o022)
    try:
        out = write_run(tmp_path / "run", CONFIG, _series(), {})
        (tmp_path / "plain").mkdir()
        assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE((tmp_path / "plain").stat().st_mode) == 0o755
    finally:
        os.umask(umask)


def test_an_interrupted_write_leaves_nothing_behind(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        with staged_run(out) as tmp:
            write_run(tmp, CONFIG, _series(), {})
            (tmp / "figures" / "half.png").write_bytes(b"\x89PNG")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    assert main(["plot", str(out)]) == 2


def test_an_existing_folder_is_refused_unless_overwrite_which_replaces_it_whole(tmp_path):
    out = write_run(tmp_path / "run", CONFIG, _series(), {"run": 1})
    (out / "bag").mkdir()
    (out / "bag" / "bag.mcap").write_bytes(b"old bag")
    (out / "run.mp4").write_bytes(b"old video")
    record_outputs(out, [out / "bag" / "bag.mcap", out / "run.mp4"])
    with pytest.raises(RunFolderError, match=r"--out .*run: exists and is not empty; .*pass --overwrite"):
        write_run(out, CONFIG, _series(), {"run": 2})
    assert read_run(out).metrics == {"run": 1}
    write_run(out, CONFIG, _series(20), {"run": 2}, overwrite=True)
    run = read_run(out)
    assert run.metrics == {"run": 2} and len(run.series["t"]) == 20
    assert not (out / "bag").exists() and not (out / "run.mp4").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_out_paths_are_checked_naming_the_path(tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(RunFolderError, match=r"--out .*file: is a file, not a folder"):
        check_out_path(a_file)
    with pytest.raises(RunFolderError, match=r"the parent folder .*missing does not exist"):
        check_out_path(tmp_path / "missing" / "run")
    (tmp_path / "empty").mkdir()
    assert check_out_path(tmp_path / "empty") == tmp_path / "empty"  # an empty folder is fine


def test_a_folder_without_manifest_is_refused_by_plot_report_and_render(tmp_path, capsys):
    out = write_run(tmp_path / "run", CONFIG, _series(), {})
    (out / MANIFEST).unlink()
    for command in ("plot", "report", "render"):
        assert main([command, str(out)]) == 2
        assert "manifest.json is missing, so the run was not written to the end" in capsys.readouterr().err


def test_a_truncated_series_is_refused_with_its_cause_not_a_zlib_error(tmp_path, capsys):
    out = write_run(tmp_path / "run", CONFIG, _series(2000), {})
    npz = out / "timeseries.npz"
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2])
    assert main(["plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"timeseries.npz is {len(data) // 2} bytes, manifest.json says {len(data)} (truncated" in err
    record_outputs(out, [npz])  # even when the manifest agrees, the archive itself is checked
    with pytest.raises(RunFolderError, match=r"timeseries.npz cannot be read \((BadZipFile|zlib|OSError|ValueError|EOF)"):
        read_run(out)


def test_a_bag_of_another_run_or_an_empty_bag_is_refused(tmp_path, capsys):
    out = write_run(tmp_path / "run", CONFIG, _series(), {})
    (out / "bag").mkdir()
    (out / "bag" / "bag.mcap").write_bytes(b"")
    assert main(["report", str(out)]) == 2
    assert "bag/bag.mcap'] are not part of this run" in capsys.readouterr().err
    assert not (out / "report.html").exists()


def test_outputs_made_later_are_added_to_the_manifest(tmp_path):
    out = write_run(tmp_path / "run", CONFIG, _series(), {})
    assert main(["plot", str(out), "--dpi", "40"]) == 0
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert "figures/ground_track.png" in files
    assert main(["plot", str(out), "--dpi", "60"]) == 0  # re-drawn at another size: still complete
    read_run(out)
    (out / "figures" / "ground_track.png").write_bytes(b"")  # but not when a file changes behind its back
    with pytest.raises(RunFolderError, match=r"figures/ground_track.png is 0 bytes, manifest.json says \d+"):
        read_run(out)


def test_metrics_json_is_strict_with_non_finite_values_as_null(tmp_path):
    out = write_run(tmp_path / "run", CONFIG, _series(), {"status": "ok", "status_reason": None})
    write_metrics(out, {"e_x": float("nan"), "nested": {"r": np.float64("inf")}, "ok": 1.5,
                        "status": "ok", "status_reason": None})
    metrics = _strict_load(out / "metrics.json")
    assert metrics["e_x"] is None and metrics["nested"]["r"] is None and metrics["ok"] == 1.5
    assert metrics["non_finite"] == ["e_x", "nested.r"]
    assert "['e_x', 'nested.r'] were not finite (written as null)" in metrics["status_reason"]
    read_run(out)  # the manifest follows the rewrite
    with pytest.raises(ValueError, match=r"not finite, cannot be written as JSON: \['a\[1\]'\]"):
        dumps_json({"a": [1.0, float("nan")]})
    assert json.loads(dumps_json({"a": np.arange(2)})) == {"a": [0, 1]}


def test_the_series_archive_deflates_what_shrinks_and_stores_noise_reading_back_exactly(tmp_path):
    import zipfile

    from flatfloor.io.runfolder import write_npz

    rng = np.random.default_rng(3)
    n = 20_000
    arrays = {"t": np.arange(n) * 0.01, "noise": rng.normal(size=(n, 7)), "valves": rng.random((n, 8)) < 0.01,
              "wide": np.arange(n) * 0.01, "small": np.array([1.5, -2.0]), "empty": np.zeros((0, 3)),
              "scalar": np.float64(4.25), "ints": np.arange(n, dtype=np.int32) % 7}
    arrays["wide"] = np.asfortranarray(np.stack([arrays["t"]] * 3, axis=1))  # not C-contiguous
    path = write_npz(tmp_path / "s.npz", arrays)
    with np.load(path) as z:
        assert sorted(z.files) == sorted(arrays)
        for key, value in arrays.items():
            assert z[key].dtype == np.asarray(value).dtype and np.array_equal(z[key], value), key
    kinds = {i.filename[:-4]: i.compress_type for i in zipfile.ZipFile(path).infolist()}
    assert kinds["noise"] == zipfile.ZIP_STORED
    assert kinds["valves"] == kinds["t"] == kinds["ints"] == zipfile.ZIP_DEFLATED
    stored = tmp_path / "stored.npz"
    np.savez(stored, **arrays)
    assert path.stat().st_size < 0.8 * stored.stat().st_size  # the compressible arrays were deflated
    packed = tmp_path / "packed.npz"
    np.savez_compressed(packed, **arrays)
    assert path.stat().st_size < 1.1 * packed.stat().st_size  # the stored noise costs little


def test_an_atomic_write_is_whole_or_not_at_all_and_has_the_users_permissions(tmp_path):
    import os
    import stat

    from flatfloor.io.atomic import atomic_write

    target = tmp_path / "a.yaml"
    umask = os.umask(0o022)
    try:
        atomic_write(target, "old: 1\n")
        assert stat.S_IMODE(target.stat().st_mode) == 0o644
    finally:
        os.umask(umask)

    def refuse(path):
        assert path.read_text() == "new: 2\n"  # the check reads what was written
        raise ValueError("not a platform (test)")

    with pytest.raises(ValueError, match="not a platform"):
        atomic_write(target, "new: 2\n", check=refuse)
    assert target.read_text() == "old: 1\n" and [p.name for p in tmp_path.iterdir()] == ["a.yaml"]
    atomic_write(target, b"new: 3\n", durable=True)
    assert target.read_text() == "new: 3\n" and [p.name for p in tmp_path.iterdir()] == ["a.yaml"]
