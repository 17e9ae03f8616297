"""The asyncio face of the client: :class:`AsyncGripper`, a thin layer over
:class:`~seagrip.clients.client.Gripper` (same arguments, same errors).

    async with AsyncGripper("gripper", connect="tcp/127.0.0.1:7447") as g:
        handle = await g.grasp(type="fingertip")
        print(await handle.wait(timeout=10.0))     # a Result: holding, failed, ...
        async for event in g.events():              # every event, as it arrives
            print(event.kind)
            if event.kind == "grasp_done":
                break
        await (await g.release()).wait(timeout=10.0)

Blocking calls run in a worker thread (:func:`asyncio.to_thread`); callbacks of the zenoh
threads reach the event loop through ``call_soon_threadsafe``.
"""

from __future__ import annotations

import asyncio
import functools
from collections.abc import AsyncIterator, Callable
from typing import Any

from .client import Gripper
from .handles import RequestHandle, Result
from .messages import Event, State

__all__ = ["AsyncGripper", "AsyncHandle"]


class AsyncHandle:
    """An awaitable view of a :class:`~seagrip.clients.handles.RequestHandle`: ``request``,
    ``reply`` and ``sync`` (the handle itself); ``await wait(timeout)`` as its ``wait``."""

    def __init__(self, handle: RequestHandle):
        self.sync = handle
        self.request = handle.request
        self.reply = handle.reply

    @property
    def done(self) -> bool:
        return self.sync.done

    async def wait(self, timeout: float | None = None) -> Result:
        """The request's :class:`~seagrip.clients.handles.Result`, as the handle's ``wait``;
        the same errors."""
        return await asyncio.to_thread(self.sync.wait, timeout)


class AsyncGripper:
    """``Gripper`` for asyncio. ``sync`` is the underlying :class:`Gripper`."""

    def __init__(self, *args: Any, **kwargs: Any):
        self.sync = Gripper(*args, **kwargs)

    async def __aenter__(self) -> AsyncGripper:
        await asyncio.to_thread(self.sync.open)
        return self

    async def __aexit__(self, *exc: object) -> None:
        await asyncio.to_thread(self.sync.close)

    async def _call(self, method: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        return await asyncio.to_thread(functools.partial(method, *args, **kwargs))

    async def state(self, timeout: float | None = None, max_age: float | None = None) -> State:
        """The latest :class:`State`, as :meth:`Gripper.state` (``max_age`` [s]: at most that
        old; waits up to ``timeout`` [s] for one)."""
        return await self._call(self.sync.state, timeout, max_age)

    async def wait_state(
        self, predicate: Callable[[State], bool], timeout: float | None = None
    ) -> State:
        return await self._call(self.sync.wait_state, predicate, timeout)

    async def info(self, timeout: float | None = None) -> dict[str, Any]:
        return await self._call(self.sync.info, timeout)

    async def grasp(self, **fields: Any) -> AsyncHandle:
        """As :meth:`Gripper.grasp` (keyword arguments)."""
        return AsyncHandle(await self._call(self.sync.grasp, **fields))

    async def transition(self, ratio: float = 0.5, timeout: float | None = None) -> AsyncHandle:
        return AsyncHandle(await self._call(self.sync.transition, ratio, timeout))

    async def release(self, timeout: float | None = None) -> AsyncHandle:
        return AsyncHandle(await self._call(self.sync.release, timeout))

    async def move(self, aperture: float, **fields: Any) -> AsyncHandle:
        """As :meth:`Gripper.move`: ``aperture`` [m], ``speed`` [m/s]."""
        return AsyncHandle(await self._call(self.sync.move, aperture, **fields))

    async def reset(self, **fields: Any) -> AsyncHandle:
        return AsyncHandle(await self._call(self.sync.reset, **fields))

    async def stop(self, timeout: float | None = None) -> dict[str, Any]:
        return await self._call(self.sync.stop, timeout)

    async def clear_fault(self, timeout: float | None = None) -> dict[str, Any]:
        return await self._call(self.sync.clear_fault, timeout)

    async def set_sea(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        return await self._call(self.sync.set_sea, *args, **kwargs)

    async def events(self, maxsize: int = 1024) -> AsyncIterator[Event]:
        """Every event from now on, until the loop breaks out (the oldest are dropped when the
        consumer falls ``maxsize`` behind)."""
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[Event] = asyncio.Queue(maxsize)

        def put(event: Event) -> None:
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(event)

        unsubscribe = self.sync.on_event(lambda e: loop.call_soon_threadsafe(put, e))
        try:
            while True:
                yield await queue.get()
        finally:
            unsubscribe()
