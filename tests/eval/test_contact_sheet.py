"""Contact sheets: tile times, the grid layout, and a rendered sheet through the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import tyro

from ghost_jax.eval.contact_sheet import SheetError, grid, heading_deg, sheet_times


def test_sheet_times_hand_computed():
    np.testing.assert_allclose(sheet_times(2.0, 0.5), [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(sheet_times(2.2, 0.5), [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(sheet_times(10.0, 1.0, start_s=3.0, end_s=5.5), [3.0, 4.0, 5.0])
    np.testing.assert_allclose(sheet_times(1.5, 0.5, end_s=9.0), [0.0, 0.5, 1.0, 1.5])
    with pytest.raises(SheetError, match="every"):
        sheet_times(2.0, 0.0)
    with pytest.raises(SheetError, match="outside"):
        sheet_times(2.0, 0.5, start_s=3.0)


def test_heading_of_a_yaw_quaternion():
    for yaw in (-120.0, 0.0, 35.0, 170.0):
        half = np.radians(yaw) / 2
        assert heading_deg(np.array([np.cos(half), 0.0, 0.0, np.sin(half)])) == pytest.approx(yaw)


def test_grid_layout_and_labels():
    tiles = [np.full((30, 40, 3), 10 * k, np.uint8) for k in range(7)]
    sheet = grid(tiles, [f"{k}s" for k in range(7)], columns=3, title="toy")
    assert sheet.size == (3 * 40, 3 * 30 + 20)  # 3 rows below a 20 px title bar
    px = np.asarray(sheet)
    assert (px[20 + 30 + 25, 40 + 30] == 40).all()  # tile 4 (row 1, column 1), below its label
    assert (px[20 + 2 * 30 + 25, 40 + 30] == 255).all()  # no tile 8: white background
    assert sheet.getpixel((2, 22)) == (0, 0, 0)  # the label's black box on tile 0
    assert grid(tiles[:2], ["a", "b"], columns=5).size == (80, 30)  # columns capped, no title
    with pytest.raises(SheetError):
        grid([], [], columns=3)


def _gl_or_skip():
    from ghost_jax.eval.video import NoGLBackend, gl_context

    try:
        ctx, _ = gl_context(64, 64)
        ctx.free()
    except NoGLBackend as err:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {err}")


def test_sheet_command_renders_the_expected_tiles(tmp_path):
    _gl_or_skip()
    from PIL import Image

    from ghost_jax.cli.motion import MotionCommand, run

    out = tmp_path / "squat.png"
    cmd = tyro.cli(MotionCommand, args=["sheet", "squat", "--out", str(out), "--every", "1.0",
                                        "--columns", "4", "--tile", "48"])
    assert run(cmd) == 0
    with Image.open(out) as img:  # squat: 7.0 s -> tiles at 0, 1, ..., 7 s: 8 tiles, 2 rows
        assert img.size == (4 * 48, 2 * 48 + 20)
        px = np.asarray(img.convert("RGB"))
    robot = px[20 + 16:20 + 48, :48].astype(int)  # first tile, below its label
    assert robot.std() > 5  # something was drawn, not a flat colour
