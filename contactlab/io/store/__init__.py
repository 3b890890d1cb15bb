"""The project store: a folder with one SQLite database; see :mod:`.project` for the guarantees.

- :mod:`.project`: :class:`Project` (open/create, transactions, reads, edits)
- :mod:`.records`: the records it returns and importers fill, and :func:`current_fit`
- :mod:`.history`: undo and redo over the append-only history
- :mod:`.schema`: the DDL, its version and migrations
- :mod:`.connection`: the SQLite connection and its transactions
- :mod:`.rows`: table rows to records and back
- :mod:`.batches`: merging an import into the database

Everything callers need is re-exported here: ``from contactlab.io.store import Project``.
All SQL of the project lives in this package.
"""

from contactlab.io.store.project import Project, acting_as, default_actor
from contactlab.io.store.records import (
    FIT_KINDS,
    ITEM_STATUSES,
    REVIEW_STATUSES,
    Fit,
    FitIn,
    HistoryEntry,
    ImportBatch,
    Item,
    ItemIn,
    Pair,
    PairIn,
    Person,
    PersonIn,
    Review,
    Snapshot,
    current_fit,
    current_frame_fits,
    fit_frame,
)
from contactlab.io.store.schema import DB_NAME, MIGRATIONS, SCHEMA_VERSION

__all__ = [
    "DB_NAME", "FIT_KINDS", "ITEM_STATUSES", "MIGRATIONS", "REVIEW_STATUSES", "SCHEMA_VERSION",
    "Fit", "HistoryEntry", "ImportBatch", "Item", "ItemIn", "Pair", "PairIn", "Person", "PersonIn",
    "Project", "Review", "Snapshot", "acting_as", "current_fit", "default_actor",
    "FitIn", "current_frame_fits", "fit_frame",
]
