"""ROS message machinery shared by the readers and the writers (ROS 2 CDR and ROS 1 wire formats).

Modules, named for what they do:

- :mod:`~ilctool.io.ros.definitions`: the ``.msg`` texts and type hashes of the messages
  ilctool writes (:func:`msgdef`, ``RIHS01``, ``MD5``), :func:`normalize_msgtype`;
- :mod:`~ilctool.io.ros.payloads`: batches of serialised messages as a ``(n, W)`` matrix
  (:class:`Payloads`) and the decoding errors;
- :mod:`~ilctool.io.ros.decode`: the vectorised decoder of the standard types;
- :mod:`~ilctool.io.ros.layouts`: fixed CDR layouts from a log's own definition (px4_msgs);
- :mod:`~ilctool.io.ros.fallback`: the per-message path on rosbags objects;
- :mod:`~ilctool.io.ros.dispatch`: :func:`decode_batch`, which picks among the three;
- :mod:`~ilctool.io.ros.encode`: the vectorised encoder used by :mod:`ilctool.io.writers`.

Dependencies run one way: definitions, payloads <- decode, layouts, fallback <- dispatch;
encode uses definitions and payloads only. Nothing here imports the readers.
"""

from __future__ import annotations

__all__: list[str] = []
