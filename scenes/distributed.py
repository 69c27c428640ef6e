"""Ray, for runs that outgrow one machine (``--ray ADDRESS`` on ``scenes build`` and the
``eval`` commands). Ray is an extra (``pip install 'freegrasp[ray]'``); nothing imports it
unless ``--ray`` is given.

``ADDRESS`` is what ``ray.init`` takes: ``auto`` (the cluster this machine belongs to),
``ray://HEAD:10001`` (a remote head), or ``local`` (start Ray on this machine, e.g. to
try it). Every node needs FreeGrasp installed, and the dataset and output folders on a
file system all nodes share: workers read scenes and write results by path.

Work is submitted in order and results are consumed in submission order, so a run on Ray
gives the same results as a local run with any worker count.
"""

from __future__ import annotations

from typing import Any

from scenes.errors import FreeGraspError

RAY_EXTRA = "pip install 'freegrasp[ray]'"


class RayError(FreeGraspError):
    """Ray is missing, or the cluster cannot be reached."""


def connect(address: str) -> Any:
    """The ``ray`` module, connected to ``address`` (see the module docstring); a running
    connection (``ray.init`` called before, e.g. by a test) is reused."""
    try:
        import ray
    except ImportError as err:
        raise RayError(f"--ray needs the ray package ({err}): {RAY_EXTRA}") from None
    if not ray.is_initialized():
        try:
            ray.init(address=None if address == "local" else address, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RayError(f"cannot connect to Ray at {address!r}: {first}; start the "
                           "cluster (`ray start --head`) or give --ray local") from None
    return ray


def cluster_cpus(ray: Any) -> int:
    """How many CPUs the connected cluster offers (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))
