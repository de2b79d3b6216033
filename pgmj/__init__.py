"""pgmj: policy-gradient agents on MuJoCo models of the cart-pole and the F1TENTH car.

Importing pgmj chooses a headless GL backend when none was chosen (see
`pgmj.render.choose_gl_backend`) and registers the Gymnasium ids ``pgmj/...``.
"""

from pgmj.render import choose_gl_backend

choose_gl_backend()

from pgmj import envs  # noqa: E402  (registers the Gymnasium ids)
from pgmj.tasks import ALL_TASKS, load  # noqa: E402

__version__ = "0.1.0"
__all__ = ["ALL_TASKS", "load", "envs", "__version__"]
