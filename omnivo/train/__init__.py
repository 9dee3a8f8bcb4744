"""Training of the learned models: one loop (:mod:`.trainer`) for the paper's three stages.

A stage (:mod:`.stages`) says how to build its model, data, loss and validation; the loop does
AdamW + schedule (:mod:`.schedule`), mixed precision on accelerators, DDP (:mod:`.distributed`,
:mod:`.sampler`), resumable checkpoints (:mod:`.checkpoint`), logs (:mod:`.logs`) and the model
card (:mod:`.model_card`).  Stage 1, the normal estimator: :mod:`.normal_stage`, :mod:`.normal_data`.
"""
