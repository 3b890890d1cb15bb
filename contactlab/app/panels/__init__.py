"""The window's side panels: items, persons and pair, correspondences, description, fit, review.

Panels display and forward: they emit what the user chose and are refreshed
from the workbench's state; the fit and review panels come with the small
binder that ties them to the workbench's live fit and review.
"""

from contactlab.app.panels.correspondences import CorrespondencesPanel
from contactlab.app.panels.description import DescriptionPanel
from contactlab.app.panels.items import ItemsPanel
from contactlab.app.panels.persons import PersonsPanel
from contactlab.app.panels.fit import FitCoordinator, FitPanel
from contactlab.app.panels.review import ReviewCoordinator, ReviewPanel

__all__ = ["CorrespondencesPanel", "DescriptionPanel", "FitCoordinator", "FitPanel", "ItemsPanel", "PersonsPanel",
           "ReviewCoordinator", "ReviewPanel"]
