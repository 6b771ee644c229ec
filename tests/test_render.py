"""Pictures from the library: a GIF of an episode with render.animate."""
import jax
import numpy as np
import pytest
from PIL import Image
from test_env import ENV, empty_state

import jaxnav
from jaxnav.env import render


def test_animate_writes_a_gif_from_stacked_or_listed_states(tmp_path):
    params = jaxnav.make("training")[1]
    box = [[6.0, 4.0], [7.0, 4.0], [7.0, 6.0], [6.0, 6.0]]
    listed = [empty_state(params, [1.5 + 0.4 * t, 5.0], 0.0, [8.5, 5.0], [box]) for t in range(9)]
    states = jax.tree.map(lambda *xs: np.stack(xs), *listed)  # stacked along time, as a scan returns them
    path = str(tmp_path / "gif" / "episode.gif")
    assert render.animate(path, ENV, states, params, title=lambda t: f"step {t}", max_frames=4, beams=False) == 4
    with Image.open(path) as gif:
        assert gif.n_frames == 4 and gif.size[0] > 100  # states 0, 3, 6 and the last, 8
    assert render.animate(str(tmp_path / "b.gif"), ENV, listed[:3], params, title="three", beams=False) == 3
    with pytest.raises(ValueError, match="non-empty list"):
        render.animate(str(tmp_path / "c.gif"), ENV, [], params)
    with pytest.raises(ValueError, match="non-empty list"):
        render.animate(str(tmp_path / "c.gif"), ENV, listed[0], params)  # one unstacked state



def test_importing_render_leaves_the_callers_backend_alone():
    import subprocess
    import sys

    code = ("import matplotlib; matplotlib.use('svg'); import jaxnav.env.render; "
            "import matplotlib.pyplot as plt; assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
