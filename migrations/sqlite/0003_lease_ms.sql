-- the lease of the job's holder in ms, renewed by each stored point as by the heartbeat
-- (`lienm serve --lease-s`)
ALTER TABLE jobs ADD COLUMN lease_ms INTEGER NOT NULL DEFAULT 60000;
