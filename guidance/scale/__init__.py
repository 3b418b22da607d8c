"""The scale-out (issue 15 part 3): a global map of a whole site and a dense window that scrolls.

Modules: store (every point, bucketed by coarse cell) -> coarse (occupancy and a capped
distance bound on 1 m cells) -> site_map (the two, and scan merges) -> route (weighted A* over
the coarse cells) -> window (an ObstacleMap around the vehicle, refilled from the store) ->
hierarchy (the route, then the cover-seeking planner inside the window) -> fly (the
GuidanceStack on the window, steered by the route's local goals). Nothing here changes
``ObstacleMap`` or the planner: the cage flies as before.
"""
