"""Deployments: basis and proxy state variables and graphs replicated across processes (the
paper's deployments). Above ``gsv.io``, below the CLI; nothing below imports it.

- :class:`Deployment`: one process's basis state variables (written through its
  :class:`DeploymentWriter`, committed to its :class:`Store`, then published), its published
  basis GSVs, and the proxies (:class:`~gsv.ProxyStateVariable`, :class:`ProxyGSV`) it keeps
  of other deployments' states (docs/deployments.md);
- transports (:class:`Transport`): :class:`ZenohTransport` (Eclipse Zenoh, the default),
  :class:`NatsTransport` (through a NATS server, the scale-out option) and
  :class:`MemoryNetwork` (in process, with seeded faults, for tests);
- the wire format (:func:`decode`, docs/wire-format.md): versioned msgpack that clients
  without gsv can read.
"""

from ._deployment import DeployError, Deployment, DeploymentWriter, SourceStatus
from ._memory import MemoryNetwork, MemoryTransport
from ._nats import NatsTransport
from ._proxy_graph import ProxyGSV
from ._store import Store, StoredSamples, StoreError
from ._transport import Subscription, Transport, TransportError, key_chunk, name_of_chunk
from ._wire import (
    FORMAT_VERSION,
    EdgeSpec,
    Heartbeat,
    Samples,
    StateSpec,
    Topology,
    WireError,
    decode,
    encode_batch,
    encode_heartbeat,
    encode_topology,
)
from ._zenoh import ZenohTransport

__all__: list[str] = [
    "FORMAT_VERSION",
    "DeployError",
    "Deployment",
    "DeploymentWriter",
    "EdgeSpec",
    "Heartbeat",
    "MemoryNetwork",
    "MemoryTransport",
    "NatsTransport",
    "ProxyGSV",
    "Samples",
    "SourceStatus",
    "StateSpec",
    "Store",
    "StoreError",
    "StoredSamples",
    "Subscription",
    "Topology",
    "Transport",
    "TransportError",
    "WireError",
    "ZenohTransport",
    "decode",
    "encode_batch",
    "encode_heartbeat",
    "encode_topology",
    "key_chunk",
    "name_of_chunk",
]
