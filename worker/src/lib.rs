//! The worker that leases configuration batches from the server and runs the solver. Empty until
//! the service issue.
