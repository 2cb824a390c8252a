"""The xrct segmentation checks itself: measures on analytic volumes, refusals with the fix named,
the local threshold / background correction on a scan with a radial trend, overlays, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tifffile
import yaml

from grains.sources.segmentation import correct_background, labels_to_shapes
from grains.sources.segmentation_checks import SegmentationLimits, centroids_outside, measure_segmentation, radial_trend
from grains.sources.xrct import XRCTSource
from grains.synthetic.scans import packed_scan
from shapeclone.cli import main
from shapeclone.errors import InputError


def write_scan(tmp_path, name="scan.tif", **kw):
    scan = packed_scan(**kw)
    path = tmp_path / name
    tifffile.imwrite(path, scan.grey)
    return path, scan


def balls(spec, n=48):
    idx = np.indices((n, n, n), dtype=float)
    labels = np.zeros((n, n, n), np.int32)
    for lab, (c, r) in enumerate(spec, start=1):
        labels[sum((idx[d] - c[d]) ** 2 for d in range(3)) <= r * r] = lab
    return labels


def test_record_of_labelled_balls_is_their_voxel_counts():
    labels = balls([((12, 12, 12), 8.0), ((30, 30, 30), 4.0), ((30, 12, 36), 5.0), ((0, 40, 40), 6.0), ((40, 40, 8), 1.5)])
    vox = np.bincount(labels.ravel())[1:]
    rec = measure_segmentation(labels, (labels > 0).astype(float), SegmentationLimits(), min_voxels=50, drop_border=True)
    assert rec["grains"] == 5 and rec["largest_label"] == 1 and rec["largest_voxels"] == vox[0]
    assert rec["largest_fraction"] == pytest.approx(vox[0] / vox.sum())
    big = vox[vox >= 50]  # the 1.5-voxel speck is debris
    assert rec["largest_to_median"] == pytest.approx(vox[0] / np.median(big))
    assert rec["border_fraction"] == pytest.approx(1 / 5)  # the ball centred on the x = 0 face
    # interior: balls 1-3 (d_eq 16, 8, 10 voxels) and the speck (under min_voxels): one in four cut by the resolution
    assert rec["unresolved_fraction"] == pytest.approx(1 / 4)


def test_radial_trend_is_the_slope_over_the_contrast():
    n = 40
    rng = np.random.default_rng(1)
    mask = rng.random((n, n, n)) < 0.5
    y, z = np.meshgrid(np.arange(n) - (n - 1) / 2, np.arange(n) - (n - 1) / 2, indexing="ij")
    r = np.hypot(y, z) / (n / 2)
    flat = np.where(mask, 1.0, 0.2)
    assert radial_trend(flat, mask)["radial_trend"] == pytest.approx(0.0, abs=1e-9)
    ramp = np.where(mask, 1.0 - 0.3 * r[None], 0.2)  # the solid darkens by 0.3 from axis to rim
    rec = radial_trend(ramp, mask)
    inside = np.broadcast_to(r <= 1, mask.shape)
    contrast = np.median(ramp[mask & inside]) - 0.2
    assert rec["radial_trend"] == pytest.approx(-0.3 / contrast, rel=0.03)
    assert rec["solid_fraction_by_shell"] == pytest.approx([0.5] * 8, abs=0.03)
    # about another axis the same ramp is no radial trend of that axis
    assert abs(radial_trend(np.moveaxis(ramp, 0, 2), np.moveaxis(mask, 0, 2), axis=0)["radial_trend"]) > 0.0
    assert radial_trend(np.moveaxis(ramp, 0, 2), np.moveaxis(mask, 0, 2), axis=2)["radial_trend"] == pytest.approx(
        rec["radial_trend"]
    )


def test_gaussian_background_flattens_a_smooth_drift():
    n = 48
    idx = np.indices((n, n, n), dtype=float)
    drift = 1.0 - 0.5 * (((idx[1] - n / 2) ** 2 + (idx[2] - n / 2) ** 2) / (n / 2) ** 2)
    rng = np.random.default_rng(2)
    phase = np.where(rng.random((n, n, n)) < 0.4, 1.0, 0.3)
    corrected = correct_background(phase * drift * 1000, "gaussian", 4.0)
    solid = phase == 1.0
    rim = (drift > 0.5) & (drift < 0.6)
    # the grains' grey level at the rim was 45 % below the centre's; corrected, within 10 %
    before = (phase * drift)[solid & rim].mean() / (phase * drift)[solid & ~rim & (drift > 0.95)].mean()
    after = corrected[solid & rim].mean() / corrected[solid & ~rim & (drift > 0.95)].mean()
    assert before < 0.6 and abs(after - 1.0) < 0.1
    assert correct_background(phase, "none") is phase


def test_centroid_outside_names_a_ring_grain():
    n = 30
    idx = np.indices((n, n, n), dtype=float) - 14.5
    ring = (np.hypot(idx[0], idx[1]) - 7.0) ** 2 + idx[2] ** 2 <= 2.5**2
    ball = idx[0] ** 2 + idx[1] ** 2 + (idx[2] - 9) ** 2 <= 3.5**2
    labels = np.where(ring, 1, np.where(ball, 2, 0)).astype(np.int32)
    shapes, _ = labels_to_shapes(labels, id_prefix="t")
    assert centroids_outside(shapes) == ["t-0001"]


@pytest.fixture(scope="module")
def trend_scan(tmp_path_factory):
    return write_scan(tmp_path_factory.mktemp("trend"), rim_drop=0.6, seed=0, n=40)


def test_a_trend_left_by_the_global_threshold_is_refused_with_the_fix(trend_scan):
    path, _scan = trend_scan
    with pytest.raises(InputError) as err:
        XRCTSource(path=str(path)).load()
    msg = str(err.value)
    assert msg.startswith(f"{path}: segmentation check radial_trend = -0.8")
    assert "parents.checks.max_radial_trend = 0.15" in msg and "parents.threshold: local" in msg
    assert "parents.background: gaussian" in msg


def test_the_local_threshold_recovers_the_grains_of_a_trend_scan(trend_scan, tmp_path):
    path, scan = trend_scan
    src = XRCTSource(path=str(path), threshold="local")
    pop = src.load()
    # 26 balls clear of every face; Otsu's global threshold finds 19 of them whole
    assert abs(len(pop) - scan.whole) <= 1
    rec = pop.report["segmentation"]
    assert rec["failed_checks"] == [] and rec["radial_trend_checked"] is False
    assert not list(tmp_path.iterdir())  # plain library use writes nothing
    files = src.write_outputs(tmp_path)
    assert json.loads((tmp_path / "segmentation" / "segmentation.json").read_text())["grains"] == rec["grains"]
    pngs = sorted((tmp_path / "segmentation").glob("overlay_*.png"))
    assert [p.stem for p in pngs] == ["overlay_x0010", "overlay_x0020", "overlay_x0030", "overlay_y0020", "overlay_z0020"]
    from matplotlib.image import imread

    assert imread(pngs[0]).shape[:2] == (3 * 40, 3 * 40)
    assert files["segmentation_overlays"] == str(tmp_path / "segmentation")


def test_a_scan_that_segments_into_one_grain_is_refused_with_what_to_change(tmp_path):
    path, scan = write_scan(tmp_path, binder=True, seed=1, n=40)
    with pytest.raises(InputError) as err:
        XRCTSource(path=str(path)).load()
    msg = str(err.value)
    assert msg.startswith(
        f"{path}: segmentation check largest_fraction = 1 is past its limit parents.checks.max_largest_fraction"
    )
    assert "(1 grain, the largest 100% of the solid)" in msg and "multiotsu" in msg and "lower parents.h" in msg
    # the fix it names: the upper of three Otsu classes separates the grains from the binder
    pop = XRCTSource(path=str(path), threshold="multiotsu").load()
    assert abs(len(pop) - scan.whole) <= 3 and pop.report["segmentation"]["failed_checks"] == []


def test_refuse_false_reports_and_loads(trend_scan, caplog):
    path, _ = trend_scan
    pop = XRCTSource(path=str(path), checks={"refuse": False}).load()
    assert pop.report["segmentation"]["failed_checks"] == ["radial_trend"] and len(pop) == 19
    assert "past its limits (parents.checks.refuse is false): radial_trend" in caplog.text


def test_cli_extract_of_a_merged_scan_exits_2_with_one_sentence_and_writes_the_overlays(tmp_path, capsys):
    path, _ = write_scan(tmp_path, binder=True, seed=1, n=40)
    out = tmp_path / "run"
    config = {
        "name": "merged",
        "output": str(out),
        "steps": ["extract"],
        "parents": {"name": "xrct", "path": str(path)},
        "descriptors": ["volume_surface"],
    }
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    assert main(["extract", str(tmp_path / "c.yaml"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"shapeclone: input error: {path}: segmentation check largest_fraction")
    assert (out / "segmentation" / "segmentation.json").exists() and len(list((out / "segmentation").glob("*.png"))) == 5
    assert json.loads((out / "run.json").read_text())["complete"] is False
    # fixed and run again into the same folder: a run that failed before any result blocks nothing
    config["parents"]["threshold"] = "multiotsu"  # the fix the refusal names for grains in a binder
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    assert main(["extract", str(tmp_path / "c.yaml"), "--no-progress"]) == 0
    assert (out / "parents.h5").exists()


def test_the_pipeline_writes_the_sources_files_and_survives_their_failure(tmp_path):
    from types import SimpleNamespace

    from grains.sources.labelled import two_balls
    from shapeclone.pipeline import RunContext, load_parents

    path = tmp_path / "balls.tif"
    tifffile.imwrite(path, np.where(two_balls(32) > 0, 200, 40).astype(np.uint8))
    source = XRCTSource(path=str(path), checks={"max_largest_fraction": 0.7})
    logged: list[str] = []
    ctx = RunContext(SimpleNamespace(source=source), tmp_path / "run", log=logged.append)
    load_parents(ctx)
    assert ctx.files["segmentation"] == str(tmp_path / "run" / "segmentation" / "segmentation.json") and len(ctx.parents) == 2

    def broken(folder):
        raise OSError("disk full")

    source.write_outputs = broken
    load_parents(ctx)  # the parents still load; the failure is one warning
    assert len(ctx.parents) == 2 and any("warning: the source's files" in m and "disk full" in m for m in logged)
