-- What the worker holding a lease says it is doing ('preparing': building or reading the
-- two-body tables; 'solving'), so that job progress can show work that `done` does not yet.
-- Reset on every new lease.
ALTER TABLE batches ADD COLUMN phase TEXT;
