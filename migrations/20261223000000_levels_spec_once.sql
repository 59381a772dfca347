-- A level's N, order, two-body flag and configuration count are the job's stored plan
-- (jobs.spec); the copies in `levels` were written but never read, and had to be kept in
-- step by hand as the rounds grew the plan. The merged state stays: done, stats,
-- residual_max, solve_seconds.
ALTER TABLE levels DROP COLUMN n;
ALTER TABLE levels DROP COLUMN ord;
ALTER TABLE levels DROP COLUMN two_body;
ALTER TABLE levels DROP COLUMN configs;
