# The assignment's exact execution rule (§6): turn in place until the heading is within 1° of
# w*, then drive straight at ‖w*‖. The defaults (`marsnav config show`) use the certified rule
# with a 10° tolerance instead: the filter then certifies the heading actually driven.
#   marsnav verify --config configs/assignment.yaml ...
#   marsnav deploy --config configs/assignment.yaml
rover: {execution: assignment, align_tolerance_deg: 1}
