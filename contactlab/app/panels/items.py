"""The items panel: the project's items with their status, which items (mine or all), and the status filter."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox, QGroupBox, QHBoxLayout, QLabel, QListWidget, QListWidgetItem, QVBoxLayout, QWidget,
)

from contactlab.io.store import ITEM_STATUSES
from contactlab.workbench.session import ITEM_SCOPES


class ItemsPanel(QGroupBox):
    """The project's items with their status; ``item_chosen(item_id)``."""

    item_chosen = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Items", parent)
        self.scope = QComboBox()
        self.scope.addItems(list(ITEM_SCOPES))
        self.scope.setToolTip("The items assigned to you (contactlab assign), or every item of the project")
        self.filter = QComboBox()
        self.filter.addItems(["all", *ITEM_STATUSES])
        self.list = QListWidget()
        layout = QVBoxLayout(self)
        row = QHBoxLayout()
        row.addWidget(self.scope, 1)
        row.addWidget(QLabel("Status"))
        row.addWidget(self.filter, 1)
        layout.addLayout(row)
        layout.addWidget(self.list)
        self.list.itemActivated.connect(self._chosen)
        self.list.itemClicked.connect(self._chosen)
        self._items: list = []

    @property
    def shown_items(self) -> list:
        """The items the list shows (those passing the status filter), in order."""
        return list(self._items)

    def set_items(self, items: list, current_id: int | None, scope: str | None = None) -> None:
        """Show ``items`` (store Items, already filtered by the session), selecting ``current_id``; ``scope``:
        what the scope box says (``my items`` or ``all items``)."""
        if scope is not None and scope != self.scope.currentText():
            self.scope.blockSignals(True)
            self.scope.setCurrentText(scope)
            self.scope.blockSignals(False)
        self._items = list(items)
        self.list.blockSignals(True)
        self.list.clear()
        for item in self._items:
            row = QListWidgetItem(f"{item.name}   [{item.status}]")
            row.setData(Qt.ItemDataRole.UserRole, item.id)
            self.list.addItem(row)
            if item.id == current_id:
                self.list.setCurrentItem(row)
        self.list.blockSignals(False)

    def _chosen(self, row: QListWidgetItem) -> None:
        self.item_chosen.emit(int(row.data(Qt.ItemDataRole.UserRole)))
