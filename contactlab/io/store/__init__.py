"""The project store (moving into a package: see :mod:`.project`)."""

from contactlab.io.store.project import *  # noqa: F403
from contactlab.io.store.project import DB_NAME, MIGRATIONS, SCHEMA_VERSION, _connect, _migrate  # noqa: F401
