"""Rosbag2 bags: ``record`` (simulated bags) and ``replay`` (any bag through the predictor).

Modules: :mod:`~attitude_predictor.bag.messages` (types, definitions, hashes, QoS, CDR),
:mod:`~attitude_predictor.bag.bagwriter` (the writer: rosbag2's fields),
:mod:`~attitude_predictor.bag.staging` (every output staged, committed all or none),
:mod:`~attitude_predictor.bag.record`, :mod:`~attitude_predictor.bag.replay`,
:mod:`~attitude_predictor.bag.through_node` (``--through-node``),
:mod:`~attitude_predictor.evaluation.scoring` (numpy), :mod:`~attitude_predictor.bag.report`,
and the command-line front ends ``record_cli`` / ``replay_cli``. Nothing is imported
here, so ``attitude-predictor`` starts without loading rosbags or matplotlib.
"""

__all__: list[str] = []
