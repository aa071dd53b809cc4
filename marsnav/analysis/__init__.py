"""Analysis of the controllers in the closed loop: the heading loop as a discrete-time system
(python-control, :mod:`~marsnav.analysis.heading_analysis`, figures in
:mod:`~marsnav.analysis.heading_plots`) and what F1's turning costs over F0
(:mod:`~marsnav.analysis.fidelity_cost`). ``marsnav analyze`` (:mod:`~marsnav.analysis.cli`)."""
