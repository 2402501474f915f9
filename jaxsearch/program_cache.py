"""Traced search programs kept on disk, so that a second run skips tracing and lowering.

JAX's persistent compilation cache saves XLA's compiling, but every process still traces and
lowers each program to find its cache entry: for a rendered search (renderer, recognizer,
attention and the planner in one ``while_loop``) that took about 3 s per scene on the 2-core
VM, a third of the README's warm main job.  :func:`call` keeps the lowered program instead
(``jax.export``, serialized), in the array cache's folder (:mod:`jaxsearch.disk_cache`,
``programs/``), so a later process deserializes it in milliseconds and only loads the compiled
code.  With the cache off (the default for Python callers; the ``jaxsearch`` command turns it
on) :func:`call` traces as usual.

An entry's key holds the caller's description of everything the function closes over
(``statics``: the scene, the configs, the template...), the arguments' tree structure, shapes
and dtypes, the package's source digest, the JAX version and the backend, so a program is
never reused for another computation; a test checks that the cached program's results equal
the traced one's bit for bit.
"""

from __future__ import annotations

import collections
from collections.abc import Callable

import jax

from jaxsearch import disk_cache

__all__ = ["call"]

_LOADED: collections.OrderedDict = collections.OrderedDict()
_MAX_LOADED = 8
_UNEXPORTABLE: set[str] = set()


def _leaf(x) -> jax.Array:
    return x if isinstance(x, jax.Array) else jax.numpy.asarray(x)


def call(name: str, statics, fn: Callable, args: tuple) -> list[jax.Array]:
    """The output leaves of ``fn(*args)`` (in ``jax.tree.leaves`` order), through a program
    kept on disk when the cache is on.

    Args:
        name: the computation's name (part of the entry's file name).
        statics: everything ``fn`` depends on besides its arguments' values and the package's
            code (strings, numbers, arrays or tuples of them: see
            :func:`jaxsearch.disk_cache.key_of`).
        fn: a traceable function of ``args``, jitted (with the cache off it is called as is,
            so its own compilation cache serves repeated calls).
        args: a tuple of pytrees of arrays.
    """
    if disk_cache.enabled_folder() is None:
        return jax.tree.leaves(fn(*args))
    leaves, treedef = jax.tree.flatten(args)
    leaves = [_leaf(x) for x in leaves]

    def flat(*xs):
        return jax.tree.leaves(fn(*jax.tree.unflatten(treedef, list(xs))))

    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
    avals = tuple((tuple(s.shape), str(s.dtype)) for s in specs)
    key = disk_cache.key_of(name, (statics, str(treedef), avals))
    if key in _UNEXPORTABLE:
        return jax.tree.leaves(fn(*args))
    program = _LOADED.get(key)
    if program is None:
        exported = _exported(key, flat, specs)
        if exported is None:  # this program cannot be exported here: trace it as usual
            _UNEXPORTABLE.add(key)
            return jax.tree.leaves(fn(*args))
        program = jax.jit(exported.call)
        _LOADED[key] = program
        while len(_LOADED) > _MAX_LOADED:
            _LOADED.popitem(last=False)
    _LOADED.move_to_end(key)
    return program(*leaves)


def _exported(key: str, flat: Callable, specs) -> jax.export.Exported | None:
    """The entry ``key``'s program: read from disk, else traced, lowered and stored; None
    when it cannot be exported on this backend (an operation that ``jax.export`` refuses)."""
    path = disk_cache.entry_path("programs", key, ".jaxexp")
    try:
        return jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # noqa: BLE001 - no entry, or a torn or foreign one: export it again
        pass
    try:
        exported = jax.export.export(jax.jit(flat))(*specs)
    except ValueError:  # e.g. a custom call that export does not guarantee stable
        return None
    try:
        blob = exported.serialize()
    except ImportError:  # serializing needs flatbuffers (a dependency): run, only not kept
        return exported
    disk_cache.store(path, lambda f: f.write(blob))
    return exported
