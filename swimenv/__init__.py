"""swimenv: optimal locomotion of mechanical rectifiers (Blair & Iwasaki), as physics, an
analytic optimal-gait solver, Gymnasium environments and RL baselines.

Subpackages: :mod:`swimenv.model` (physics), :mod:`swimenv.gait` (optimal harmonic gait),
:mod:`swimenv.envs` (Gymnasium), :mod:`swimenv.expert` and :mod:`swimenv.rl` (agents).
Importing :mod:`swimenv` registers the Gymnasium ids when gymnasium is installed.
"""

__version__ = "0.1.0"

try:  # registering needs gymnasium; the physics and the solver do not.
    from swimenv.envs.registration import register_envs as _register_envs
except ImportError:  # pragma: no cover - gymnasium missing or envs not built yet
    _register_envs = None
if _register_envs is not None:
    _register_envs()
