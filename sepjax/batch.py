"""Batches of separations: vmap over any numeric leaf, chunked, sharded over devices.

``stack`` turns a list of ``Params`` with the same static fields into one
batched ``Params`` (every leaf gets a leading axis B). ``evaluate`` runs the
rollout over it in chunks of ``chunk`` samples: each chunk is one vmapped,
jit-compiled call whose batch axis is sharded over every JAX device
(``jax.sharding``; one compiled program serves every chunk, the last one
padded). It returns the §9 metrics as arrays with a leading axis B and a
per-sample status (``metrics.STATUS``): a sample that goes NaN or strikes
the tube is flagged and leaves the others untouched (vmap keeps the samples
independent).

Across processes and hosts the same code runs under
``jax.distributed.initialize()`` (``sepjax.distributed.start``): the mesh
spans every process's devices, every process passes the same batch, and each
chunk's metrics are gathered back into every process. A collective that fails
(another process died or cannot be reached) raises ``ProcessGroupLost``.
``spread`` does the same for any jitted batch (the optimiser's screen, Pareto
steps and sampled conditions).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from sepjax import distributed
from sepjax import metrics as mx
from sepjax.integrate import Trajectory, rollout

if TYPE_CHECKING:
    from sepjax.params import Params

OK, STATUS = mx.OK, mx.STATUS  # per-sample codes: metrics.status


class ProcessGroupLost(RuntimeError):
    """A multi-process batch could not exchange a chunk: another process died,
    hangs, or cannot be reached."""


class BatchResult(NamedTuple):
    metrics: mx.Metrics  # every field with a leading axis B (numpy)
    status: np.ndarray  # (B,) metrics.STATUS codes
    trajectory: Trajectory | None  # (B, S, …) when asked for

    @property
    def ok(self) -> np.ndarray:
        return self.status == OK

    def sample(self, i: int) -> mx.Metrics:
        return mx.Metrics(*(np.asarray(v)[i] for v in self.metrics))


def _statics(p):
    return jax.tree_util.tree_structure(p)


def groups(params_list: Sequence) -> list[list[int]]:
    """Indices of ``params_list`` grouped by static settings (one compiled
    program each), groups in order of first appearance, indices ascending."""
    out: dict = {}
    for i, p in enumerate(params_list):
        out.setdefault(_statics(p), []).append(i)
    return list(out.values())


def stack(params_list: Sequence[Params]) -> Params:
    """One Params with a leading batch axis on every leaf.

    Raises ValueError when the samples differ in a static field (a mode or an
    array size), which would need a separate compiled program.
    """
    if not params_list:
        raise ValueError("batch: no samples")
    first = _statics(params_list[0])
    for i, p in enumerate(params_list):
        if _statics(p) != first:
            raise ValueError(
                f"batch: sample {i} differs from sample 0 in a static setting (sim.contact, "
                "sim.dt/duration step count, sim.save_every, gaskets.max_count, …); run such "
                "groups as separate batches (params.common_slots pads different gasket counts "
                "to one slot count)"
            )
    leaves = [jax.tree_util.tree_leaves(p) for p in params_list]
    stacked = [
        np.stack([np.asarray(leaf[j], np.float64) for leaf in leaves])
        for j in range(len(leaves[0]))
    ]
    return jax.tree_util.tree_unflatten(first, stacked)


def size(batched) -> int:
    return int(np.shape(jax.tree_util.tree_leaves(batched)[0])[0])


def _run(params: Params, temperature, keep_trajectory: bool):
    r = rollout(params, temperature=temperature)
    return r.metrics, (r.trajectory if keep_trajectory else None)


@functools.cache
def _program(keep_trajectory: bool):
    """The jitted vmap of one rollout, one per ``keep_trajectory``: JAX's trace cache
    is keyed by the function, so each must be built once."""
    return jax.jit(jax.vmap(lambda p, t: _run(p, t, keep_trajectory), in_axes=(0, None)))


def mesh(devices=None) -> Mesh:
    """A one-axis ('batch') mesh over ``devices`` (default: every JAX device)."""
    devices = jax.devices() if devices is None else devices
    return Mesh(np.asarray(devices), ("batch",))


def evaluate(
    batched: Params,
    *,
    chunk: int = 64,
    temperature=None,
    keep_trajectory: bool = False,
    devices=None,
    progress: bool = False,
    on_chunk: Callable[[int, int, BatchResult], None] | None = None,
    start: int = 0,
) -> BatchResult:
    """Run every sample of ``batched`` (from ``stack``) from index ``start`` on.

    ``chunk`` samples per call (rounded up to a multiple of the device count);
    memory is bounded by one chunk. ``on_chunk(lo, hi, result)`` is called as
    each chunk completes (for incremental writing). Returns numpy arrays for
    samples ``start:``.
    """
    b = size(batched)
    if not 1 <= chunk:
        raise ValueError(f"chunk = {chunk}: must be >= 1")
    n_dev = mesh(devices).devices.size
    chunk = -(-min(chunk, max(b - start, 1)) // n_dev) * n_dev
    tau = mx.DEFAULT_TEMPERATURE if temperature is None else temperature
    tau = tuple(jnp.asarray(v, jnp.float64) for v in tau)
    fn = _program(keep_trajectory)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=b, initial=start, unit="run", desc="batch")
    parts = []
    try:
        for lo in range(start, b, chunk):
            hi = min(lo + chunk, b)
            idx = np.minimum(np.arange(lo, lo + chunk), b - 1)  # pad with the last sample
            part = jax.tree_util.tree_map(lambda a, idx=idx: np.asarray(a)[idx], batched)
            metrics, traj = spread(fn, (part, tau), (True, False), devices=devices)
            metrics = jax.tree_util.tree_map(lambda a, n=hi - lo: np.asarray(a)[:n], metrics)
            if traj is not None:
                traj = jax.tree_util.tree_map(lambda a, n=hi - lo: np.asarray(a)[:n], traj)
            status = mx.status(metrics)
            res = BatchResult(metrics, status, traj)
            parts.append(res)
            if on_chunk is not None:
                on_chunk(lo, hi, res)
            if bar is not None:
                bar.update(hi - lo)
    finally:
        if bar is not None:
            bar.close()
    return concatenate(parts)


def _place(tree, sharding):
    """Every leaf of ``tree`` as one global array on ``sharding``. Under
    jax.distributed every process holds the whole value and hands JAX the
    shards its own devices take."""
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)

    def one(a):
        a = np.asarray(a)
        return jax.make_array_from_callback(a.shape, sharding, lambda i: a[i])

    return jax.tree_util.tree_map(one, tree)


@contextlib.contextmanager
def _collective():
    """A failed exchange between processes as ProcessGroupLost."""
    try:
        yield
    except (ValueError, RuntimeError) as e:  # how the runtime reports a lost peer (gloo)
        raise ProcessGroupLost(str(e).strip().splitlines()[0]) from None


def _gather(fn, args: tuple):
    """``fn(*args)`` (``fn`` jitted, ``args`` global arrays) as host numpy arrays in
    every process. Across processes the program is compiled first and run once every
    process has compiled it (``distributed.barrier``); the gather is the one
    collective of a call."""
    if jax.process_count() == 1:
        return jax.tree_util.tree_map(np.asarray, fn(*args))
    with _collective():
        program = fn.lower(*args).compile()
        distributed.barrier("sepjax: every process has compiled the program")
        return multihost_utils.process_allgather(program(*args), tiled=True)


def sync(name: str) -> None:
    """Wait until every process reaches ``sync(name)`` (nothing in one process)."""
    if jax.process_count() > 1:
        with _collective():
            distributed.barrier(name)


def spread(fn, args: tuple, batched: Sequence[bool], *, out_axis: int | None = 0, devices=None):
    """``fn(*args)`` with each argument flagged in ``batched`` split along its
    leading axis over the devices of ``mesh(devices)`` (under jax.distributed,
    every process's) and the others replicated; ``fn`` is jitted and vmapped
    over that axis (or reduces over it).

    Every process passes the same arguments and gets every output back as host
    arrays. The batched arguments are padded with their last row to a multiple
    of the device count, and every output leaf is cut back along ``out_axis``.
    With ``out_axis=None`` (outputs that reduce over the batch, where a padded
    row would count) a batch that does not divide runs whole on every device.
    With one device in all and ``devices`` not given this is ``fn(*args)``.
    """
    if devices is None and jax.device_count() == 1:
        return fn(*args)
    m = mesh(devices)
    n_dev = m.devices.size
    sizes = {size(a) for a, b in zip(args, batched) if b}
    if len(sizes) != 1:
        raise ValueError(f"spread: the batched arguments need one leading size, not {sizes}")
    (b,) = sizes
    pad = -b % n_dev
    split = pad == 0 or out_axis is not None
    if pad and split:
        rows = np.minimum(np.arange(b + pad), b - 1)
        args = tuple(
            jax.tree_util.tree_map(lambda x: np.asarray(x)[rows], a) if f else a
            for a, f in zip(args, batched)
        )
    whole = NamedSharding(m, PartitionSpec())
    parts = NamedSharding(m, PartitionSpec("batch")) if split else whole
    placed = tuple(_place(a, parts if f else whole) for a, f in zip(args, batched))
    out = _gather(fn, placed)
    if pad and split:
        out = jax.tree_util.tree_map(lambda x: np.take(x, np.arange(b), axis=out_axis), out)
    return out


def concatenate(parts: Sequence[BatchResult]) -> BatchResult:
    if not parts:
        raise ValueError("batch: nothing evaluated")

    def cat(*xs):
        return np.concatenate(xs)

    metrics = jax.tree_util.tree_map(cat, *[p.metrics for p in parts])
    traj = None
    if parts[0].trajectory is not None:
        traj = jax.tree_util.tree_map(cat, *[p.trajectory for p in parts])
    return BatchResult(metrics, np.concatenate([p.status for p in parts]), traj)
