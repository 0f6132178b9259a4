-- the tongue a continuation step jumped over to reach the point, e.g. "7:1 with NNM5"
-- (continuation.skip_tongues_from_harmonic); NULL for an ordinary step
ALTER TABLE points ADD COLUMN skipped TEXT;
