"""The annotation domain, free of Qt.

``regions`` holds the 75-region contact scheme (:class:`RegionScheme`): which
region every face and vertex of a body topology belongs to, the left/right
mirror maps and the coarser levels of 37, 17 and 9 regions.
``build_regions`` regenerates Anny's committed region table.
"""
