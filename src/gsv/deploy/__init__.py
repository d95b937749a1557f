"""Deployments: basis and proxy state variables and graphs replicated across processes (the
paper's deployments). Above ``gsv.io``, below the CLI; nothing below imports it.

So far: the wire format (:mod:`gsv.deploy._wire`, docs/wire-format.md): what a deployment
publishes of its basis state variables (samples, catch-up answers, heartbeats), encoded with
msgpack (the ``deploy`` extra) so that clients without gsv can read it; and the durable store
(:class:`Store`, SQLite in WAL mode) of a deployment's samples by sequence number.
"""

from ._store import Store, StoredSamples, StoreError
from ._wire import (
    FORMAT_VERSION,
    Heartbeat,
    Samples,
    WireError,
    decode,
    encode_batch,
    encode_heartbeat,
)
from ._zenoh import ZenohTransport

__all__: list[str] = [
    "FORMAT_VERSION",
    "Heartbeat",
    "Samples",
    "Store",
    "StoreError",
    "StoredSamples",
    "WireError",
    "ZenohTransport",
    "decode",
    "encode_batch",
    "encode_heartbeat",
]
