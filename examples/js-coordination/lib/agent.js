'use strict';
class AgentSession { constructor() { throw new Error('agent level: not yet'); } }
module.exports = { AgentSession };
