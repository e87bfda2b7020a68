"""One sweep across processes and hosts (README, "Across processes and hosts").

Every process runs the same command with its own ``--process-id``. ``start``
joins them into one JAX runtime (gloo collectives between CPU processes);
``jax.devices()`` then lists every process's devices, ``batch.evaluate``'s
mesh spans them, and each process builds the same points and computes its
share of every chunk. Process 0 alone writes files.

A process that dies or stops answering makes the others' next chunk fail
(``batch.ProcessGroupLost``, at once when its connection closes; JAX itself
aborts a process whose peers send no heartbeat for ``heartbeat`` seconds). A
process that cannot reach the coordinator fails after ``timeout`` seconds
with ``JoinError``; process 0, whose peers never come, is aborted by JAX
after the same time. No wait is unbounded.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass

TIMEOUT_S = 60  # joining the group
HEARTBEAT_S = 30  # a silent process counts as lost after this
# How long a process waits at a barrier for the others: a peer may still be
# compiling the same gradient program, 1-3 minutes on a loaded 2-core machine.
BARRIER_S = 900


class JoinError(RuntimeError):
    """The process group could not be formed."""


@dataclass(frozen=True)
class Group:
    """Where to join: all None lets JAX read the cluster's environment (SLURM,
    Open MPI, …); else coordinator "HOST:PORT", process count and this id."""

    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None

    def __post_init__(self):
        given = [v is not None for v in (self.coordinator, self.num_processes, self.process_id)]
        if any(given) and not all(given):
            raise ValueError(
                "--coordinator, --num-processes and --process-id: give all three "
                "(or --distributed alone, to read them from the cluster)"
            )
        if (  # all three are given, or none
            self.coordinator is not None
            and self.num_processes is not None
            and self.process_id is not None
        ):
            host, _, port = self.coordinator.rpartition(":")
            if not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(
                    f"--coordinator {self.coordinator!r}: must be HOST:PORT with a port in 1..65535"
                )
            if self.num_processes < 1:
                raise ValueError(f"--num-processes = {self.num_processes}: must be >= 1")
            if not 0 <= self.process_id < self.num_processes:
                raise ValueError(
                    f"--process-id = {self.process_id}: must be in [0, {self.num_processes - 1}]"
                )


def start(group: Group, *, timeout: int = TIMEOUT_S, heartbeat: int = HEARTBEAT_S) -> None:
    """Join ``group`` before the process's first computation; JoinError names
    the coordinator and JAX's reason."""
    import jax

    if group.coordinator is not None and group.process_id != 0:
        # JAX aborts the process (no Python exception) when it cannot register
        # with the coordinator: find it first, within the same time limit.
        reach(group.coordinator, timeout)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(
            group.coordinator,
            group.num_processes,
            group.process_id,
            initialization_timeout=timeout,
            heartbeat_timeout_seconds=heartbeat,
        )
    except Exception as e:  # JAX raises RuntimeError, ValueError or its own kinds here
        where = group.coordinator or "the cluster's coordinator"
        reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise JoinError(
            f"could not join the process group at {where} within {timeout} s ({reason})"
        ) from None


def reach(coordinator: str, timeout: float) -> None:
    """Return once ``coordinator`` (HOST:PORT) accepts a TCP connection; JoinError
    after ``timeout`` seconds of refusals."""
    host, _, port = coordinator.rpartition(":")
    deadline = time.monotonic() + timeout
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=1.0).close()
            return
        except OSError as e:
            if time.monotonic() >= deadline:
                raise JoinError(
                    f"could not join the process group at {coordinator} within "
                    f"{timeout} s (nothing answers there: {e.strerror or e})"
                ) from None
            time.sleep(0.25)


def barrier(name: str, timeout: float = BARRIER_S) -> None:
    """Return once every process has called ``barrier(name)``; nothing in one process.

    The wait is the coordination service's, ``timeout`` seconds. A collective's
    first use has gloo's own 30 s for every peer to arrive, and a peer that is
    still compiling the program lags longer under load (a two-process run failed
    with "Gloo context initialization failed: DEADLINE_EXCEEDED"), so a spanning
    program runs only after this barrier. A peer that dies fails the wait after
    ``HEARTBEAT_S``.
    """
    # The client multihost_utils itself reaches this way: JAX has no public handle.
    from jax._src import distributed as jax_distributed

    client = jax_distributed.global_state.client
    if client is not None:
        client.wait_at_barrier(name, int(timeout * 1000))


def writes() -> bool:
    """Whether this process writes the outputs (process 0, or a lone process)."""
    import jax

    return jax.process_index() == 0
