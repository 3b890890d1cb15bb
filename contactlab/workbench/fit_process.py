"""The live fit in its own process, so that it never holds the window's GIL.

:class:`ProcessFitWorker` has the methods of :class:`~contactlab.workbench.live.FitWorker`
and runs one in a ``spawn``-ed process (one torch thread) on that process's
own body model; requests and cancels go down a pipe, progress and outcomes
come back up it, into the same one-slot mailbox and outbox, and ``notify()``
wakes the owner as the thread worker does. The process starts with the first
request, or earlier by :meth:`ProcessFitWorker.warm`: when Live is switched
on, and in the app as soon as the body model has loaded
(``LiveFitting.warm_on_load``), so that the first fit pays no process start,
import or model load; it then waits idle and serves every later fit.

In the process a sender thread, not the fit, writes to the pipe: a step's
full vertices (about 330 kB) do not fit the pipe's buffer, and the fit would
otherwise wait at each step for the window's reader thread, which waits for
the window's GIL (held through a scene render). While the sender is busy the
fit's steps replace one another in the mailbox, so the newest goes next. The
sender, not the fit, keeps to :data:`~contactlab.workbench.live.MAX_RATE_HZ`:
the fit posts every step and a step that comes sooner than that after the
last one sent waits for its turn (unless a newer one replaces it), so a fit
that steps a little slower than the cap has every step drawn (before, the fit
dropped a step that came too soon, and at 16 steps a second about one in five
never reached the window).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

from contactlab.workbench.live import MAX_RATE_HZ, FitRequest, FitWorker, Mailbox


def forward(mailbox: Mailbox, wake: threading.Event, send: Callable[[tuple], None], interval: float) -> None:
    """The sender thread of the fit process: whenever ``wake`` is set, the newest progress of ``mailbox``
    and its outcomes go to ``send``; a progress goes no sooner than ``interval`` seconds after the last one
    sent (meanwhile a newer step replaces it: the newest goes). Returns when the pipe is closed."""
    sent_at = -math.inf
    while True:
        wake.wait()
        time.sleep(max(0.0, sent_at + interval - time.monotonic()))
        wake.clear()
        progress, outcomes = mailbox.take_progress(), mailbox.take_outcomes()
        try:
            if progress is not None:
                send(("progress", progress))
                sent_at = time.monotonic()
            for outcome in outcomes:
                send(("outcome", outcome))
        except (BrokenPipeError, OSError):
            return


def _serve(model_name: str, connection) -> None:
    """The fit process: a :class:`FitWorker` thread on its own body model, driven over ``connection``."""
    import torch

    from contactlab.body import load_body_model

    torch.set_num_threads(1)
    worker = FitWorker(load_body_model(model_name), max_rate_hz=math.inf)  # every step posted: the sender paces
    send_lock = threading.Lock()
    wake = threading.Event()
    worker.notify = wake.set  # from the fit thread: it never waits for the pipe

    def send(message: tuple) -> None:
        with send_lock:
            connection.send(message)

    threading.Thread(target=forward, args=(worker, wake, send, 1.0 / MAX_RATE_HZ), name="contactlab-fit-sender",
                     daemon=True).start()
    worker.prepare()
    from contactlab.body.posing import posed_vertices

    posed_vertices(worker.model, worker.model.neutral_params(2))  # the first forward pass is the slow one
    worker.start()
    send(("ready", None))
    while True:
        try:
            command, *args = connection.recv()
        except (EOFError, OSError):
            command = "stop"
        if command == "submit":
            worker.config = args[1]
            worker.submit(args[0])
        elif command == "cancel":
            worker.cancel(args[0])
        else:
            worker.stop()
            return


class ProcessFitWorker(Mailbox):
    """A :class:`FitWorker` in its own process (``spawn``, one torch thread): the fit never holds the
    window's GIL. Same methods as :class:`FitWorker`; ``config`` goes with each request. A reader
    thread moves what the process sends into the mailbox and outbox and calls ``notify()``."""

    def __init__(self, model_name: str, config=None, notify: Callable[[], None] | None = None) -> None:
        import multiprocessing

        super().__init__(notify)
        context = multiprocessing.get_context("spawn")
        self.config = config
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(model_name, child), daemon=True, name="contactlab-fit")
        self._send_lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, name="contactlab-fit-reader", daemon=True)
        self.ready = threading.Event()  # set once the process has loaded its body model
        self._submitted = -1  # the newest generation sent: a process that dies fails it

    def start(self) -> None:
        """Nothing yet: the process starts with the first request or :meth:`warm` (a headless session that
        never fits never starts it)."""

    def warm(self) -> None:
        """Start the process now (it loads its body model: a few seconds, once)."""
        with self._send_lock:
            if self._process.pid is None:
                self._process.start()
                self._reader.start()

    def _send(self, *message) -> None:
        if self._process.pid is None:
            if message[0] != "submit":
                return
            self.warm()
        with self._send_lock:
            try:
                self._connection.send(message)
            except (BrokenPipeError, OSError):
                self.post_outcome("failed", message[1].generation if message[0] == "submit" else -1,
                                  "the fit process has stopped")

    def submit(self, request: FitRequest) -> None:
        self._submitted = request.generation
        self._send("submit", request, self.config)

    def cancel(self, generation: int) -> None:
        self._send("cancel", generation)

    def stop(self, timeout_s: float = 10.0) -> None:
        if self._process.pid is None:
            return
        self._send("stop")
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout_s)
        self._connection.close()

    def _read(self) -> None:
        while True:
            try:
                kind, value = self._connection.recv()
            except (EOFError, OSError):
                self._process.join(2.0)
                if self._process.exitcode not in (0, None):  # died, not stopped: the running fit never ends
                    self.post_outcome("failed", self._submitted, f"the fit process stopped (exit code "
                                      f"{self._process.exitcode})")
                return
            if kind == "ready":
                self.ready.set()
            elif kind == "progress":
                self.post_progress(value)
            else:
                self.post_outcome(*value)
