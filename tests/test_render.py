"""Headless rendering: frames are non-blank, change when the arm moves, videos are written."""

import mujoco
import numpy as np
import pytest

from mjxreward.video import rendering as render

XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 3"/>
    <geom type="plane" size="2 2 .1" rgba=".8 .8 .8 1"/>
    <body pos="0 0 .3">
      <joint name="j" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 .5 0 0" size=".04" rgba=".2 .3 .9 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def frames():
    m = mujoco.MjModel.from_xml_string(XML)
    qpos = np.array([[0.0], [0.0], [1.2]])
    ee = np.array([[0.5, 0, 0.3], [0.5, 0, 0.3], [0.18, 0.47, 0.3]])
    return render.render_frames(m, qpos, ee_path=ee, target=[0.3, 0.3, 0.3], width=96, height=72)


def test_frames_nonblank_and_move(frames):
    assert frames.shape == (3, 72, 96, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 5  # not a uniform image
    np.testing.assert_array_equal(frames[0], frames[1])  # same state, same picture
    assert np.abs(frames[2].astype(int) - frames[0].astype(int)).mean() > 1.0


def test_write_videos(frames, tmp_path):
    mp4 = render.write_video(frames, tmp_path / "a.mp4", fps=5)
    gif = render.write_video(frames, tmp_path / "a.gif", fps=5)
    assert (tmp_path / "a.mp4").stat().st_size > 100 and open(mp4, "rb").read(12)[4:8] == b"ftyp"
    assert open(gif, "rb").read(6) in (b"GIF89a", b"GIF87a")
    with pytest.raises(ValueError, match="unknown video format"):
        render.write_video(frames, tmp_path / "a.avi")
    with pytest.raises(ValueError, match="shape"):
        render.write_video(frames[0], tmp_path / "b.gif")


def test_per_frame_obstacle_radii_are_drawn_on_a_copy():
    """The workspace level's radii: a sphere grown per frame changes the picture, radius 0
    hides it, and the caller's model keeps its own size."""
    m = mujoco.MjModel.from_xml_string(XML.replace(
        "</worldbody>", '<geom name="ball" type="sphere" pos=".3 -.3 .3" size=".05" rgba=".9 .1 .1 1"/></worldbody>'))
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball")
    qpos = np.zeros((3, 1))
    f = render.render_frames(m, qpos, width=96, height=72, obstacle_radii=np.array([[0.05], [0.15], [0.0]]),
                             obstacle_geoms=[ball])
    plain = render.render_frames(m, qpos[:1], width=96, height=72)
    np.testing.assert_array_equal(f[0], plain[0])
    red = lambda img: int(((img[..., 0] > 150) & (img[..., 1] < 80)).sum())  # noqa: E731
    assert red(f[1]) > 2 * red(f[0]) > 0 and red(f[2]) == 0
    assert m.geom_size[ball, 0] == 0.05


def test_bad_qpos_shape():
    m = mujoco.MjModel.from_xml_string(XML)
    with pytest.raises(ValueError, match=r"qpos must have shape \(T, 1\)"):
        render.render_frames(m, np.zeros((2, 3)))


def test_missing_backend_names_package(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_SELECTED", None)
    monkeypatch.setattr(render, "_try_backend", lambda name: "cannot open display")
    with pytest.raises(render.RenderingUnavailable, match="libosmesa6"):
        render.select_gl_backend()


def test_episode_frames_end_at_done_and_draw_the_workspace_radii():
    """A recorded workspace episode is drawn up to its first ``done``, with each frame's
    obstacle radii (userdata), not the model's."""
    from mjxreward.envs import make

    env = make("A", "sa", randomize="workspace")
    T = 4
    mocap = np.repeat(np.asarray(env._data0.mocap_pos)[None], T, 0)
    userdata = np.zeros((T, env.mj_model.nuserdata))
    userdata[:, 0] = [0.03, 0.03, 0.12, 0.12]  # obstacle 0 grows at frame 2
    ep = {"qpos": np.repeat(env.scene.home_qpos[None], T, 0), "mocap_pos": mocap,
          "userdata": userdata, "ee": np.repeat(np.asarray(env.scene.home_ee)[None], T, 0),
          "done": np.array([0.0, 0.0, 1.0, 1.0])}
    f = render.episode_frames(env, ep, width=96, height=72)
    assert f.shape == (3, 72, 96, 3)  # up to the first done
    np.testing.assert_array_equal(f[0], f[1])
    assert np.abs(f[2].astype(int) - f[1].astype(int)).sum() > 0


def test_the_shadow_map_fits_the_frame_and_the_callers_model_keeps_its_own(monkeypatch):
    """Frames of 96 x 72 draw a 256-texel shadow map (two texels per pixel of the longer
    side), not MuJoCo's 4,096: the picture differs from the full map's at a few shadow-edge
    pixels (so the map did change), against 8% of the pixels for no shadow at all, and the
    caller's model is not changed."""
    m = mujoco.MjModel.from_xml_string(XML)
    full_size = m.vis.quality.shadowsize
    assert full_size == 4096 and render.shadow_map_size(full_size, 96, 72) == 256
    qpos = np.array([[0.0], [1.2]])
    small = render.render_frames(m, qpos, width=96, height=72)
    assert m.vis.quality.shadowsize == full_size
    monkeypatch.setattr(render, "SHADOW_TEXELS_PER_PIXEL", 10_000)  # the model's own map
    full = render.render_frames(m, qpos, width=96, height=72)
    changed = lambda a, b: float((a != b).any(-1).mean())  # noqa: E731  (share of pixels)
    unlit = mujoco.MjModel.from_xml_string(XML.replace('<light pos="0 0 3"/>',
                                                       '<light pos="0 0 3" castshadow="false"/>'))
    shadowless = render.render_frames(unlit, qpos, width=96, height=72)
    assert 0 < changed(small, full) < 0.01 < 0.05 < changed(shadowless, full)
