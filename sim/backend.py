"""SUMO backends: libsumo (default, in-process) or TraCI (GUI, several worlds in one process).

The SUMO binaries come from the ``eclipse-sumo`` wheel; nothing is looked up or changed at import.
"""

from __future__ import annotations

import itertools
import os
from typing import Any, Literal

from rampnet.common.errors import ConfigError, SimulationError

__all__ = ["Backend", "BackendName", "sumo_binary"]

BackendName = Literal["libsumo", "traci"]
_labels = itertools.count()
_libsumo_in_use = False


def sumo_binary(tool: str = "sumo") -> str:
    """Path of a SUMO executable (``sumo``, ``sumo-gui``, ``netconvert``) from the wheel."""
    import sumo  # noqa: PLC0415 - importing it sets SUMO_HOME, so only when a binary is needed

    path = os.path.join(sumo.SUMO_HOME, "bin", tool)
    if not os.path.isfile(path):
        raise SimulationError(f"SUMO executable {tool!r} not found at {path!r}")
    return path


class Backend:
    """A running SUMO simulation behind the libsumo or TraCI API.

    Parameters
    ----------
    name : {"libsumo", "traci"}
        ``"libsumo"`` runs SUMO in this process (fastest, one simulation per process);
        ``"traci"`` talks to a SUMO subprocess over a socket.
    gui : bool
        Run ``sumo-gui`` (TraCI only).
    """

    def __init__(self, name: BackendName = "libsumo", gui: bool = False) -> None:
        if name not in ("libsumo", "traci"):
            raise ConfigError(f"backend must be 'libsumo' or 'traci', got {name!r}")
        if gui and name == "libsumo":
            raise ConfigError("the GUI needs backend='traci' (libsumo cannot drive sumo-gui)")
        self.name = name
        self.gui = gui
        self.api: Any = None
        self._label: str | None = None

    @property
    def running(self) -> bool:
        return self.api is not None

    def start(self, args: list[str]) -> Any:
        """Start SUMO with command-line ``args`` (without the binary) and return the API object."""
        global _libsumo_in_use
        self.close()
        cmd = [sumo_binary("sumo-gui" if self.gui else "sumo"), *args]
        try:
            if self.name == "libsumo":
                if _libsumo_in_use:
                    raise SimulationError(
                        "libsumo runs one simulation per process and another World holds it; "
                        "close it, use backend='traci', or run the second world in a subprocess"
                    )
                import libsumo

                libsumo.start(cmd)
                _libsumo_in_use = True
                self.api = libsumo
            else:
                import traci

                self._label = f"rampnet-{os.getpid()}-{next(_labels)}"
                traci.start(cmd, label=self._label)
                self.api = traci.getConnection(self._label)
        except SimulationError:
            raise
        except Exception as exc:  # libsumo raises TraCIException / FatalTraCIError
            self.api = None
            raise SimulationError(f"SUMO failed to start ({' '.join(cmd)}): {exc}") from exc
        return self.api

    def close(self) -> None:
        """Stop the simulation if one is running."""
        global _libsumo_in_use
        if self.api is None:
            return
        try:
            self.api.close()
        except Exception:  # noqa: BLE001 - a dead SUMO cannot be closed twice; nothing to keep
            pass
        finally:
            if self.name == "libsumo":
                _libsumo_in_use = False
            self.api = None
