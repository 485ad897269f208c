// The protocols this implementation speaks (features `protocol:<name>`, R1804).
'use strict';

const { CCP } = require('./ccp');
const { COORDINATOR_PROTO, BATCH_PROTO } = require('./variants');

const { HCP } = require('./hcp');

const PROTOCOLS = { ccp: CCP, 'ccp-coordinator': COORDINATOR_PROTO, 'ccp-batch': BATCH_PROTO, hcp: HCP };

module.exports = { PROTOCOLS };
