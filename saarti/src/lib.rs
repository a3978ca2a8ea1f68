//! saarti: the runner that drives the SAA-RTI stages in one process or across processes, and the tools
//! around it (scenarios, records, pictures).

pub mod output;
pub mod pipeline;
pub mod record;
pub mod render;
pub mod run;
pub mod scenario;
pub mod stages;
pub mod strategy;
pub mod summary;
pub mod svg;
