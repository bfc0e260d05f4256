"""The env's auto-reset: after a step, reset only the k done envs and write their rows into the next root.

TorchRL's ``maybe_reset`` calls ``reset`` with a ``_reset`` mask: the base env and every transform then build
full-batch (B-row) reset outputs, and ``_update_during_reset`` merges them into the input with one ``where`` per
key over all B rows. With k of B = 256 envs done per step (k is 1-5 in training), that costs more than the task's
own math. :func:`maybe_reset_rows` gives the same TensorDict, key by key (tests/test_env_contract.py compares it with
TorchRL's path): the base env resets just the k rows (:meth:`envs.batched_env.ImitationEnv.reset_row_entries`, a
flat dict {key: (k, ...) tensor}), each transform applies its reset effect to those k rows (:func:`row_resets`),
and the rows are written into copies of the input's entries (the input is never written into: its tensors are the
last step's "next" entries).

A transform has a k-row reset effect here if it defines ``reset_rows(rows) -> rows`` (the project's transforms,
envs/transforms.py) or is one of TorchRL's InitTracker, StepCounter without max_steps, or a non-random
TensorDictPrimer with constant defaults (what make_env and the trainer add). Any other transform, an inverse
transform, nested reset keys or a full reset: :func:`row_resets` gives None and TorchRL's own path runs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import InitTracker, StepCounter, TensorDictPrimer, TransformedEnv
from torchrl.envs.transforms import Compose, Transform

from platform import keys

#: a transform's reset effect on the k reset rows: a flat dict {key (str, or tuple when nested): (k, ...) tensor}
RowReset = Callable[[dict], dict]


def unchecked(source: Mapping, batch_size: torch.Size | tuple[int, ...], device: torch.device | str | None) -> TensorDict:
    """A TensorDict of ``source`` without TensorDict's shape and device checks, for entries whose shapes the env
    made itself. The checked constructor costs 65 us for the env's 17 entries where this costs 5 us (B = 256, one
    torch thread), and the env builds two to three of them a step."""
    return TensorDict._new_unsafe(dict(source), batch_size=batch_size, device=device)


def flat_transforms(transform: Transform | None) -> list[Transform]:
    """The leaf transforms of a (nested) Compose, in application order (none for None)."""
    if transform is None:
        return []
    if isinstance(transform, Compose):
        # nn.Module's registry rather than Compose.transforms: Module.__getattr__ costs tens of us a step on a busy host
        return [leaf for t in transform._modules["transforms"]._modules.values() for leaf in flat_transforms(t)]
    return [transform]


def _rows_of(rows: dict) -> int:
    """k, the number of reset rows of a flat row dict (its done flag is always there)."""
    return rows[keys.DONE].shape[0]


def _row_reset_of(transform: Transform, env: TransformedEnv) -> RowReset | None:
    """The reset effect of ``transform`` on the k reset rows (what TorchRL's reset + merge leaves in them), or None if
    it has no known k-row form."""
    if transform.in_keys_inv:  # an inverse transform: TorchRL's path
        return None
    if hasattr(transform, "reset_rows"):  # the project's transforms (envs/transforms.py)
        return transform.reset_rows
    if type(transform) is InitTracker and list(transform.reset_keys) == ["_reset"]:
        init_key = transform.init_keys[0]
        return lambda rows: {**rows, init_key: torch.ones((_rows_of(rows), 1), dtype=torch.bool)}
    if type(transform) is StepCounter and transform.max_steps is None and list(transform.reset_keys) == ["_reset"]:
        count_key = transform.step_count_keys[0]
        return lambda rows: {**rows, count_key: torch.zeros((_rows_of(rows), 1), dtype=torch.int64)}
    if type(transform) is TensorDictPrimer and not transform.random and not transform.call_before_env_reset:
        defaults = transform.default_value
        if callable(defaults) or not all(isinstance(v, (int, float)) for v in defaults.values()):
            return None
        specs = {key: env.observation_spec[key] for key in transform.primers.keys(True, True)}

        def primed(rows: dict) -> dict:
            k = _rows_of(rows)
            return {**rows, **{key: torch.full((k, *spec.shape[1:]), defaults[key], dtype=spec.dtype) for key, spec in specs.items()}}

        return primed
    return None


def row_resets(env: TransformedEnv) -> list[RowReset] | None:
    """Each transform's reset effect on the k reset rows, in order; None if one has none (TorchRL's path). Cached on
    the env per transform list (a new transform gives a new list)."""
    transforms = flat_transforms(env._modules.get("_transform"))  # env.transform, without Module.__getattr__
    key = tuple(id(t) for t in transforms)
    cache = env.__dict__.get("_row_resets_cache")
    if cache is None or cache[0] != key:
        fns = [_row_reset_of(t, env) for t in transforms]
        cache = (key, None if any(f is None for f in fns) else fns)
        env.__dict__["_row_resets_cache"] = cache  # a plain attribute: nn.Module's __setattr__ would register it
    return cache[1]


def maybe_reset_rows(env: TransformedEnv, tensordict: TensorDictBase) -> TensorDictBase | None:
    """TorchRL's ``maybe_reset`` of ``tensordict`` (a step_mdp output) by k-row resets, or None where it does not
    apply (unknown transforms, nested reset keys, no done key, every env done): the caller then runs TorchRL's.

    ``env.base_env`` must have ``num_envs`` and ``reset_row_entries(ids) -> {key: (k, ...) tensor}``.
    """
    fns = row_resets(env)
    done = tensordict.get(keys.DONE, None)
    if fns is None or done is None or list(env.reset_keys) != ["_reset"]:
        return None
    ids = np.flatnonzero(done.numpy())  # a CPU bool tensor: numpy's 2 us rather than torch.nonzero's 10-30 us
    if ids.size == 0:
        return tensordict
    base = env.base_env
    if ids.size == base.num_envs:
        return None
    rows = base.reset_row_entries(ids)
    for reset in fns:
        rows = reset(rows)
    return write_rows(tensordict, rows, ids)


def write_rows(tensordict: TensorDictBase, rows: dict, ids: np.ndarray) -> TensorDictBase:
    """A copy of ``tensordict`` (B rows) whose rows ``ids`` (k,) come from ``rows`` (a flat dict, nested keys as tuples).

    TorchRL's partial-reset merge: entries only in ``rows`` get 0 in the other rows, entries only in ``tensordict``
    get 0 in the reset rows. One pass over the keys with numpy copies and row writes (a fraction of torch's
    indexing cost), one unchecked TensorDict per level.
    """
    fresh = {(key,) if isinstance(key, str) else tuple(key): value for key, value in rows.items()}
    out = _merged(tensordict, fresh, ids, ())
    for key, value in fresh.items():  # only in the reset rows: the kept rows get 0
        zeros = value.new_zeros((tensordict.shape[0], *value.shape[1:]))
        _nested_set(out, key, _merged_leaf(zeros, value, ids))
    return out


def _merged(td: TensorDictBase, fresh: dict, ids: np.ndarray, prefix: tuple) -> TensorDictBase:
    """td with rows ids merged from ``fresh`` (popping the keys it uses), recursively."""
    source = {}
    for key, value in td.items():
        if isinstance(value, TensorDictBase):
            source[key] = _merged(value, fresh, ids, (*prefix, key))
        else:
            source[key] = _merged_leaf(value, fresh.pop((*prefix, key), None), ids)
    return unchecked(source, td.batch_size, td.device)


def _nested_set(td: TensorDictBase, key: tuple, value: torch.Tensor) -> None:
    """Set a leaf at a nested key, making unchecked sub-TensorDicts on the way."""
    for name in key[:-1]:
        sub = td.get(name, None)
        if sub is None:
            sub = unchecked({}, td.batch_size[:1], td.device)
            td.set(name, sub)
        td = sub
    td.set(key[-1], value)


def _merged_leaf(value: torch.Tensor, fresh: torch.Tensor | None, ids: np.ndarray) -> torch.Tensor:
    """A copy of value (B, ...) with rows ids set to fresh (k, ...), or to 0 where fresh is None."""
    if value.requires_grad or (fresh is not None and fresh.requires_grad):  # no numpy view: torch
        merged = value.detach().clone()
        merged[torch.from_numpy(ids)] = 0 if fresh is None else fresh.detach().to(merged.dtype)
        return merged
    merged = value.numpy().copy()
    merged[ids] = 0 if fresh is None else fresh.numpy()
    return torch.from_numpy(merged)
