"""Experiment design (``armcal plan``): where to put the artifacts and how to touch them.

``space`` builds the candidate set (artifact poses in the reachable volume, touch points and
postures); ``criterion`` scores a design (I-optimal on the aligned workspace tips with a prior
on unidentified directions, or D-optimal); ``planner`` runs the exchange algorithm; ``output``
and ``sheet`` turn a plan into a scenario and an operator's sheet; ``suites`` regenerates the
shipped planned scenarios; ``check`` scores plans by simulation; ``floors`` gives the
Cramér–Rao floors of the model specs and what each artifact adds. See docs/design.md.
"""
