// The protocols this implementation speaks (features `protocol:<name>`, R1804).
'use strict';

const { CCP } = require('./ccp');

const PROTOCOLS = { ccp: CCP };

module.exports = { PROTOCOLS };
