"""The numerical simulation environment of the scheduler: prediction tables, the
frame-by-frame decision loop, the Gymnasium env, evaluation and the multi-drone study."""
