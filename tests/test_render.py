import jax
import numpy as np
import pytest
from PIL import Image

import quadjax as qj
from quadjax.render import render_frame, save_gif


def test_render_frame_and_gif(tmp_path, fly, random_states):
    p = qj.load_params("crazyflie_x")
    traj = np.asarray(
        jax.jit(fly, static_argnums=(2,))(random_states(jax.random.PRNGKey(0), p, 3), p, 1.0)
    )
    img = render_frame(traj[0], p, ref=np.zeros((1, 3)))
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    path = save_gif(traj, p, tmp_path / "flight.gif", ref=np.zeros((1, 3)), fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames == 10
    assert not list(tmp_path.glob("*.tmp"))


def test_gif_rejects_bad_shapes(tmp_path):
    with pytest.raises(ValueError, match="traj: expected shape"):
        save_gif(np.zeros((5, 2, 7)), qj.load_params("crazyflie_x"), tmp_path / "x.gif")
