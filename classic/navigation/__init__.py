"""Navigation: GPX routes (§2.5-2.17), PlanAlgo (§C.4.3), NavPointToPoint (§C.4), wall alignment (§C.4.7)."""
