//! The job-queue HTTP server. Empty until the service issue: the workspace reserves its place so
//! that the crate boundaries (physics knows nothing of HTTP/SQL/JSON; `shared` owns wire types)
//! are fixed from the start.
