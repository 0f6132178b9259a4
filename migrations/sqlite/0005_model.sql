-- the model a job runs on, as its latest run chose it (`model.kind = "auto"` resolved:
-- se2, se3 or von_karman) and why; NULL until a worker has started the job
ALTER TABLE jobs ADD COLUMN model TEXT;
ALTER TABLE jobs ADD COLUMN model_reason TEXT;
