"""``fuzzyjax sweep --distributed``: one sweep over the devices of several processes (hosts).

Every process runs the same command. :func:`initialize` joins them through JAX's distributed
runtime before anything starts a JAX backend: on a SLURM, Open MPI or Kubernetes cluster JAX finds
the coordinator, the process count and this process's rank by itself; elsewhere give them
(``--coordinator HOST:PORT --num-processes N --process-id I``). On CPUs the processes exchange
results through gloo, JAX's CPU collectives. The sweep's mesh then spans every process's devices
(:func:`fuzzyjax.sweep.point_mesh`), and process 0 alone writes the output folder.
"""

from __future__ import annotations


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None):
    """Join this process to a distributed run (``None``s: detected from the cluster's environment)."""
    given = {"coordinator": coordinator, "num_processes": num_processes, "process_id": process_id}
    if any(v is not None for v in given.values()) and any(v is None for v in given.values()):
        missing = ", ".join(f"--{k.replace('_', '-')}" for k, v in given.items() if v is None)
        raise ValueError(
            f"--distributed: give --coordinator, --num-processes and --process-id together (missing {missing})"
        )
    if num_processes is not None and process_id is not None and not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id: must be in 0..{num_processes - 1}, got {process_id}")
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator, num_processes, process_id)
    except (RuntimeError, ValueError) as e:
        raise ValueError(
            f"--distributed: could not join the run ({e}); outside SLURM, Open MPI and Kubernetes give "
            "--coordinator HOST:PORT --num-processes N --process-id I"
        ) from e
