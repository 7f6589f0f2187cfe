"""One process per robot over Zenoh: the distributed law, deployed (``vsform launch``; extra ``[runtime]``).

- :mod:`vsform.runtime.messages`: the versioned, validated message schema and the key expressions;
- :mod:`vsform.runtime.agent`: one robot's law (:class:`~vsform.runtime.agent.RobotLaw`) and its process;
- :mod:`vsform.runtime.world`: the plant and the camera (the models of :mod:`vsform.realistic`);
- :mod:`vsform.runtime.recorder`: writes the result of a run in the format of ``vsform run``;
- :mod:`vsform.runtime.launch`: starts them all (:func:`~vsform.runtime.launch.launch`);
- :mod:`vsform.runtime.security`: the run's credentials, TLS, access control and message seals
  (docs/security.md).

Zenoh (eclipse-zenoh) is imported only when a session is opened, and cryptography only where it is
installed, so this package imports without them.
"""

from vsform.runtime.config import Faults, RuntimeConfig
from vsform.runtime.launch import InsecureBusWarning, LaunchFailedError, LaunchOptions, LaunchOutcome, launch

__all__ = ["Faults", "InsecureBusWarning", "LaunchFailedError", "LaunchOptions", "LaunchOutcome", "RuntimeConfig",
           "launch"]
