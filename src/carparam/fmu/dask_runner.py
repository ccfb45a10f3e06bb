"""Run batch chunks on a standing Dask cluster (``tcp://host:port``).

The scheduler and every worker need carparam importable (``pip install -e .`` of this project) and
must reach the FMU path given (a shared file system, or the same checkout on every machine).
The per-run timeout of the local worker pool does not apply here: a worker killed by a crashing FMU
is restarted by its nanny, and a chunk that keeps killing workers comes back as one ``FmuError``.
"""

from __future__ import annotations

from carparam.errors import FmuError


def run_chunks_on_dask(address, fn, path, cases, chunks, output, options, *, timeout_s=10.0):
    """Submit one task per chunk; yield ``(range, results)`` in chunk order."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover
        raise FmuError("dask_address given but the 'distributed' package is not installed") from None
    try:
        client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise FmuError(f"Dask scheduler at {address} did not answer within {timeout_s:g} s: {exc}") from None
    try:
        futures = [client.submit(fn, path, [cases[i] for i in rng], output, options, pure=False) for rng in chunks]
        for rng, fut in zip(chunks, futures):
            try:
                res = fut.result()
            except FmuError:
                raise
            except Exception as exc:  # e.g. distributed's KilledWorker: the FMU crashed its worker repeatedly
                raise FmuError(
                    f"{path}: chunk of cases {rng.start}..{rng.stop - 1} failed on the Dask cluster at "
                    f"{address}: {type(exc).__name__}: {exc}"
                ) from None
            yield rng, res
    finally:
        client.close()
