"""Expert-driven training data: random scenes (scenes), closed-loop recording (record),
parallel resumable generation (generate). Used by `bridgead datagen`."""
