"""FreeGrasp pipeline: localize -> mark -> reason -> segment -> grasp (issue #4)."""
